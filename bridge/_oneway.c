/*  bridge/_oneway.c: the lockstep ring's usual one-way message, received and
    sent in one call each.

    The ring (docs/INTERFACES.md, "The lockstep ring") moves three one-way
    messages a tick.  In Python each one costs its receiver some ten calls
    (bridge.service.Service._handle_oneway: decode and validate of the
    message and of each attached one, the split at PASSED, the attached
    types' check, dispatch) and its sender six (bridge.client.Sender.send,
    send_bytes, encode and validate of each message made, wire.send_frames);
    a ping takes neither path.  These two functions do the same work in C:

      receive(service, frames) -> True, or NotImplemented
          Service._handle_oneway of [identity, ONEWAY, message, ATTACHED,
          ...]: decode (orjson.loads) and the compiled schema check
          (bridge._schemacheck.accept_spec with bridge.schema's table) of
          the message and each attached one, the count of attached and
          passed ones, the types the message may carry, the peer's growing
          seq, then the Pending and the handler, as Service.dispatch calls
          it.  Anything unusual (a frame that is not bytes, a message
          orjson or the compiled check does not take as it is, too many
          attached, a type it may not carry, a replayed seq, a type with no
          handler, a service whose schema is not bridge.schema's) answers
          NotImplemented before anything changed: the caller then runs the
          Python path, which refuses or normalises as it always did.  A
          handler that raises an Exception is handed to
          service._handler_failed(msg, pending, exc), dispatch's own answer.
      send(sender, first, seq, attach, passed) -> None, or NotImplemented
          bridge.client.Sender.send / send_bytes: `first` a dict (given
          `seq`, checked and encoded) or bytes (passed on as they are), the
          dicts among `attach` and `passed` given `seq` and encoded, the
          frames [ONEWAY, first, ATTACHED, attach..., PASSED, passed...]
          sent without blocking through bridge/_zmqio.c's C API (the
          capsule of bridge/_zmqio_api.h), then sender.last_seq raised.
          NotImplemented, nothing sent, when a message is not a plain dict
          that the compiled check takes as it is (bridge.schema.encode then
          normalises it or names what is wrong), orjson does not encode it,
          it is over the size limit, or the wire is not compiled.  A libzmq
          error raises pyzmq's exception, as wire.send_frames does.

    Either way a message frame may be a binary frame of bridge/ringframe.py
    (first byte 0x00): receive decodes it with rf_decode, without orjson or
    the separate schema check, into the dict the JSON path builds (the same
    keys in the same order, values and float bits); send makes one with
    rf_encode when sender.layout is True (the ring's services agreed on it,
    the ring_frames request) and the message is its layout's usual, else
    JSON as before.  A frame rf_decode does not take is declined, and the
    Python path refuses it naming the field.  frame_encode / frame_decode
    expose the codec to tests/test_ringframe.py, which compares it with the
    Python reference.

    init(...) is given, once, the Python objects these use
    (bridge/oneway.py), and the layouts (bridge.ringframe.LAYOUTS).  Every object read from a dict is held (a strong
    reference) across any call that could run Python code.  Counts and
    timings: docs/PERFORMANCE.md 17.svc and 19.ring. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include "_zmqio_api.h"
#include "_service_capi.h"
#include "../common/_dictlayout.h"

static struct
{ PyObject *loads, *dumps;		/* orjson's */
  PyObject *accept_spec, *fast;		/* bridge._schemacheck.accept_spec, bridge.schema._FAST */
  PyObject *fast_received;		/* the same checks, other spec objects: see decode_usual */
  PyObject *schema;			/* bridge.schema.SCHEMA */
  PyObject *pending_type, *defer;	/* bridge.service.Pending, DEFER */
  PyObject *oneway, *attached, *passed;	/* bridge.wire's marker frames (bytes) */
  Py_ssize_t max_bytes, max_attached, seq_memory;
  const zmqio_api *zmq;			/* bridge/_zmqio.c's C API, or NULL: send declines */
  int ready;
  /* where Pending's slots are in its instances (offsets of its member
     descriptors, in __init__'s order), or pending_slots 0: Pending is
     called instead (its __slots__ are not the eight of bridge.service) */
  Py_ssize_t pending_off[P_SLOTS];
  int pending_slots;
  Py_ssize_t max_string, max_list;	/* bridge.schema.SCHEMA's, for the binary frames */
} G;

/* interned attribute and key names */
static PyObject *one;			/* 1 */
static PyObject *s_type, *s_seq, *s_schema, *s_handlers, *s_attachable, *s_last_seq_map, *s_handled,
		*s_reply, *s_handler_failed, *s_sock, *s_underlying, *s_last_seq, *s_layout;

#define DECLINE() do { Py_INCREF(Py_NotImplemented); return Py_NotImplemented; } while (0)

/* -- the binary frames (bridge/ringframe.py, the reference) ---------------- */

/* The layouts of the ring's usual messages, given by init() from
   bridge.ringframe.LAYOUTS (derived from bridge/schema.json at start-up):
   [MARKER 0x00, kind, seq: 8 bytes LE signed, the keys' order: a byte per
   key, the fields in the schema's order].  rf_decode builds the dict the JSON path builds from the same
   message (keys type, the fields, seq, in that order; the same values and
   float bits); rf_encode makes the frame of {**m, "seq": seq}.  Both answer
   NULL, no exception set, for anything they do not take as it is: the
   caller then takes the JSON path (encode) or the Python path (decode,
   which refuses the frame naming the field). */

enum { FK_FLOAT, FK_INT, FK_BOOL, FK_ENUM, FK_STRING, FK_LIST, FK_N };
#define RF_MAX_TYPES 16
#define RF_MAX_FIELDS 64		/* and RF_MAX_FIELDS + 2 keys fit a byte each */
#define RF_MAX_ENUM 32
#define RF_HEAD 10			/* marker, kind, seq */

typedef struct
{ PyObject *name;			/* interned */
  int kind;
  Py_ssize_t nvalues;
  PyObject *values[RF_MAX_ENUM];	/* an enum's values, the schema's order */
  PyObject *last;			/* a string field's last decoded value (ASCII), reused when the same */
} rf_field;

typedef struct
{ PyObject *type;			/* interned */
  Py_ssize_t nf;
  rf_field f[RF_MAX_FIELDS];
} rf_layout;

static rf_layout RF[RF_MAX_TYPES];	/* RF[kind - 1] */
static int RF_N;			/* 0: no binary frames (not given, beyond the limits, or a big-endian host) */
static unsigned char *RF_BUF;		/* max_bytes, for rf_encode */

static PyObject *rf_dict(const rf_layout *L, const unsigned char *order, PyObject *const *got);

/* the attribute reads and writes of receive and send, each a site of
   common/_attrcache.h (obj.name as the interpreter's specialised bytecode
   reads it; the generic lookup for anything else) */
enum { AT_SVC_SCHEMA, AT_SVC_HANDLERS, AT_SVC_ATTACHABLE, AT_SVC_LAST_SEQ, AT_SVC_HANDLED, AT_SVC_HANDLED_SET,
       AT_SND_SCHEMA, AT_SND_LAYOUT, AT_SND_SOCK, AT_SOCK_UNDERLYING, AT_SND_LAST_SEQ, AT_SND_LAST_SEQ_SET, AT_N };
static phx_attr_site AT[AT_N];

static PyObject *
rf_decode(PyObject *data)
{ const unsigned char *p = (const unsigned char *)PyBytes_AS_STRING(data), *order;
  Py_ssize_t n = PyBytes_GET_SIZE(data), pos, nk;
  const rf_layout *L;
  PyObject *d = NULL, *v, *got[RF_MAX_FIELDS + 2] = { NULL };
  unsigned char seen[RF_MAX_FIELDS + 2] = { 0 };
  int64_t seq;

  if ( n > G.max_bytes || n < RF_HEAD || p[0] != 0 || p[1] < 1 || p[1] > RF_N )
    return NULL;
  L = &RF[p[1] - 1];
  nk = L->nf + 2;
  memcpy(&seq, p + 2, 8);
  if ( seq < 0 || n < RF_HEAD + nk )
    return NULL;
  order = p + RF_HEAD;			/* each key once: type 0, the fields 1..nf, seq nf + 1 */
  for(Py_ssize_t i = 0; i < nk; i++)
  { if ( order[i] >= nk || seen[order[i]] )
      return NULL;
    seen[order[i]] = 1;
  }
  pos = RF_HEAD + nk;
  got[0] = Py_NewRef(L->type);
  for(Py_ssize_t i = 0; i < L->nf; i++)
  { rf_field *f = (rf_field *)&L->f[i];
    switch(f->kind)
    { case FK_FLOAT:
      case FK_INT:
      { if ( pos + 8 > n )
	  goto fail;
	if ( f->kind == FK_FLOAT )
	{ double x;
	  memcpy(&x, p + pos, 8);
	  if ( !isfinite(x) )
	    goto fail;
	  v = PyFloat_FromDouble(x);
	} else
	{ int64_t x;
	  memcpy(&x, p + pos, 8);
	  v = PyLong_FromLongLong((long long)x);
	}
	pos += 8;
	break;
      }
      case FK_BOOL:
      case FK_ENUM:
      { unsigned b;
	if ( pos + 1 > n )
	  goto fail;
	b = p[pos++];
	if ( f->kind == FK_BOOL )
	{ if ( b > 1 )
	    goto fail;
	  v = Py_NewRef(b ? Py_True : Py_False);
	} else
	{ if ( (Py_ssize_t)b >= f->nvalues )
	    goto fail;
	  v = Py_NewRef(f->values[b]);
	}
	break;
      }
      case FK_STRING:
      { Py_ssize_t len;
	if ( pos + 2 > n )
	  goto fail;
	len = p[pos] | (p[pos + 1] << 8);
	pos += 2;
	if ( pos + len > n )
	  goto fail;
	if ( f->last && PyUnicode_GET_LENGTH(f->last) == len
	     && memcmp(PyUnicode_DATA(f->last), p + pos, (size_t)len) == 0 )
	  v = Py_NewRef(f->last);		/* the same text as last time (ASCII) */
	else
	{ if ( !(v = PyUnicode_DecodeUTF8((const char *)p + pos, len, NULL)) )
	    goto fail;
	  if ( PyUnicode_GET_LENGTH(v) > G.max_string )
	  { Py_DECREF(v);
	    goto fail;
	  }
	  if ( PyUnicode_IS_COMPACT_ASCII(v) )
	    Py_XSETREF(f->last, Py_NewRef(v));
	}
	pos += len;
	break;
      }
      default:				/* FK_LIST */
      { Py_ssize_t count;
	if ( pos + 2 > n )
	  goto fail;
	count = p[pos] | (p[pos + 1] << 8);
	pos += 2;
	if ( count > G.max_list || pos + 8 * count > n )
	  goto fail;
	if ( !(v = PyList_New(count)) )
	  goto fail;
	for(Py_ssize_t j = 0; j < count; j++)
	{ double x;
	  PyObject *o;
	  memcpy(&x, p + pos + 8 * j, 8);
	  if ( !isfinite(x) || !(o = PyFloat_FromDouble(x)) )
	  { Py_DECREF(v);
	    goto fail;
	  }
	  PyList_SET_ITEM(v, j, o);
	}
	pos += 8 * count;
      }
    }
    if ( !(got[i + 1] = v) )
      goto fail;
  }
  if ( pos != n || !(got[nk - 1] = PyLong_FromLongLong((long long)seq)) )
    goto fail;
  /* the dict, its keys in the sender's order */
  if ( !(d = rf_dict(L, order, got)) )
    goto fail;
  for(Py_ssize_t i = 0; i < nk; i++)
    Py_DECREF(got[i]);
  return d;

fail:
  PyErr_Clear();
  for(Py_ssize_t i = 0; i < RF_MAX_FIELDS + 2; i++)
    Py_XDECREF(got[i]);
  Py_XDECREF(d);
  return NULL;
}

/* the layout of a message's type t (an exact str), or NULL */
static const rf_layout *
rf_layout_of(PyObject *t)
{ for(int i = 0; i < RF_N; i++)
    if ( RF[i].type == t )
      return &RF[i];
  for(int i = 0; i < RF_N; i++)
    if ( PyUnicode_Compare(t, RF[i].type) == 0 )
      return &RF[i];
  return NULL;
}

#define RF_ROOM(k) do { if ( pos + (k) > G.max_bytes ) return NULL; } while (0)

/* the index of dict key k in L's keys' order (type 0, the fields 1..nf, seq
   nf + 1), trying `guess` first (the levels' dicts mostly follow the schema),
   or -1: not an exact str that is one of them */
static Py_ssize_t
rf_key_index(const rf_layout *L, PyObject *k, Py_ssize_t guess)
{ Py_ssize_t nk = L->nf + 2;

  if ( guess > 0 && guess <= L->nf && L->f[guess - 1].name == k )
    return guess;
  if ( k == s_type )
    return 0;
  if ( k == s_seq )
    return nk - 1;
  for(Py_ssize_t i = 0; i < L->nf; i++)
    if ( L->f[i].name == k )
      return i + 1;
  if ( !PyUnicode_CheckExact(k) )
    return -1;
  if ( PyUnicode_Compare(k, s_type) == 0 )
    return 0;
  if ( PyUnicode_Compare(k, s_seq) == 0 )
    return nk - 1;
  for(Py_ssize_t i = 0; i < L->nf; i++)
    if ( PyUnicode_Compare(k, L->f[i].name) == 0 )
      return i + 1;
  return -1;
}

static PyObject *
rf_encode(PyObject *m, PyObject *seqo)
{ const rf_layout *L;
  PyObject *t, *k, *v, *out, *val[RF_MAX_FIELDS + 2] = { NULL };
  Py_ssize_t it = 0, pos, nk, nkeys = 0, prev = 0;
  unsigned char *b = RF_BUF;
  long long seq;
  int overflow, has_seq = 0;

  if ( !RF_N || !PyDict_CheckExact(m) )
    return NULL;
  if ( !(t = PyDict_GetItemWithError(m, s_type)) || !PyUnicode_CheckExact(t) || !(L = rf_layout_of(t)) )
  { PyErr_Clear();
    return NULL;
  }
  nk = L->nf + 2;
  seq = PyLong_AsLongLongAndOverflow(seqo, &overflow);
  if ( overflow || seq < 0 || PyDict_GET_SIZE(m) < nk - 1 || PyDict_GET_SIZE(m) > nk )
  { PyErr_Clear();
    return NULL;
  }
  b[0] = 0;
  b[1] = (unsigned char)(L - RF + 1);
  { int64_t s = seq; memcpy(b + 2, &s, 8); }
  /* the keys' order of {**m, "seq": seq}, and each field's value (dict keys are
     unique: nk - 1 or nk known keys are each of them once) */
  while ( PyDict_Next(m, &it, &k, &v) )
  { Py_ssize_t x = rf_key_index(L, k, prev + 1);
    if ( x < 0 )
      return NULL;
    if ( x == nk - 1 )
      has_seq = 1;
    b[RF_HEAD + nkeys++] = (unsigned char)x;
    val[x] = v;
    prev = x;
  }
  if ( !has_seq )
    b[RF_HEAD + nkeys++] = (unsigned char)(nk - 1);
  if ( nkeys != nk )
    return NULL;
  pos = RF_HEAD + nk;
  /* the fields in the layout's order (no Python code runs below: exact types only) */
  for(Py_ssize_t i = 0; i < L->nf; i++)
  { const rf_field *f = &L->f[i];
    v = val[i + 1];
    switch(f->kind)
    { case FK_FLOAT:
      { double x;
	if ( !PyFloat_CheckExact(v) || !isfinite(x = PyFloat_AS_DOUBLE(v)) )
	  return NULL;
	RF_ROOM(8);
	memcpy(b + pos, &x, 8);
	pos += 8;
	break;
      }
      case FK_INT:
      { int64_t x;
	if ( !PyLong_CheckExact(v) )
	  return NULL;
	x = PyLong_AsLongLongAndOverflow(v, &overflow);
	if ( overflow || (x == -1 && PyErr_Occurred()) )
	{ PyErr_Clear();
	  return NULL;
	}
	RF_ROOM(8);
	memcpy(b + pos, &x, 8);
	pos += 8;
	break;
      }
      case FK_BOOL:
	if ( v != Py_True && v != Py_False )
	  return NULL;
	RF_ROOM(1);
	b[pos++] = v == Py_True;
	break;
      case FK_ENUM:
      { Py_ssize_t j;
	if ( !PyUnicode_CheckExact(v) )
	  return NULL;
	for(j = 0; j < f->nvalues && f->values[j] != v; j++)
	  ;
	if ( j == f->nvalues )
	  for(j = 0; j < f->nvalues && PyUnicode_Compare(v, f->values[j]) != 0; j++)
	    ;
	if ( j == f->nvalues )
	  return NULL;
	RF_ROOM(1);
	b[pos++] = (unsigned char)j;
	break;
      }
      case FK_STRING:
      { const char *u;
	Py_ssize_t len;
	if ( !PyUnicode_CheckExact(v) || PyUnicode_GET_LENGTH(v) > G.max_string )
	  return NULL;
	if ( !(u = PyUnicode_AsUTF8AndSize(v, &len)) )
	{ PyErr_Clear();			/* a lone surrogate: JSON's encoder decides */
	  return NULL;
	}
	if ( len > 0xffff )
	  return NULL;
	RF_ROOM(2 + len);
	b[pos] = (unsigned char)(len & 0xff);
	b[pos + 1] = (unsigned char)(len >> 8);
	memcpy(b + pos + 2, u, (size_t)len);
	pos += 2 + len;
	break;
      }
      default:				/* FK_LIST */
      { Py_ssize_t count;
	if ( !PyList_CheckExact(v) || (count = PyList_GET_SIZE(v)) > G.max_list || count > 0xffff )
	  return NULL;
	RF_ROOM(2 + 8 * count);
	b[pos] = (unsigned char)(count & 0xff);
	b[pos + 1] = (unsigned char)(count >> 8);
	pos += 2;
	for(Py_ssize_t j = 0; j < count; j++)
	{ PyObject *o = PyList_GET_ITEM(v, j);
	  double x;
	  if ( !PyFloat_CheckExact(o) || !isfinite(x = PyFloat_AS_DOUBLE(o)) )
	    return NULL;
	  memcpy(b + pos, &x, 8);
	  pos += 8;
	}
      }
    }
  }
  if ( pos > G.max_bytes )
    return NULL;
  if ( !(out = PyBytes_FromStringAndSize((const char *)b, pos)) )
    PyErr_Clear();
  return out;
}

/* drop the layouts' references (RF is zeroed: every slot, given or not) */
static void
rf_clear(void)
{ for(int i = 0; i < RF_MAX_TYPES; i++)
  { Py_CLEAR(RF[i].type);
    for(int j = 0; j < RF_MAX_FIELDS; j++)
    { rf_field *f = &RF[i].f[j];
      Py_CLEAR(f->name);
      Py_CLEAR(f->last);
      for(int k = 0; k < RF_MAX_ENUM; k++)
	Py_CLEAR(f->values[k]);
      f->nvalues = 0;
    }
    RF[i].nf = 0;
  }
}

/* init()'s layouts: a tuple of (kind, type, ((name, field kind, values), ...)),
   kinds 1, 2, ... in order; 0, or -1 with the error set.  Layouts beyond
   RF_MAX_TYPES, RF_MAX_FIELDS or RF_MAX_ENUM (a schema that grew) are not an
   error: 0 with RF_N 0, no binary frames (frames_on() False, the ring stays
   JSON), as on a big-endian host; the compiled receive and send are kept. */
static int
rf_init(PyObject *layouts)
{ Py_ssize_t nt;

  if ( !PyTuple_Check(layouts) )
    goto bad;
  if ( (nt = PyTuple_GET_SIZE(layouts)) > RF_MAX_TYPES )
    goto beyond;
  for(Py_ssize_t i = 0; i < nt; i++)
  { PyObject *l = PyTuple_GET_ITEM(layouts, i), *fields;
    rf_layout *L = &RF[i];
    if ( !PyTuple_Check(l) || PyTuple_GET_SIZE(l) != 3 || PyLong_AsLong(PyTuple_GET_ITEM(l, 0)) != i + 1
	 || !PyUnicode_CheckExact(PyTuple_GET_ITEM(l, 1)) || !PyTuple_Check(fields = PyTuple_GET_ITEM(l, 2)) )
      goto bad;
    if ( PyTuple_GET_SIZE(fields) > RF_MAX_FIELDS )
      goto beyond;
    L->nf = PyTuple_GET_SIZE(fields);
    L->type = Py_NewRef(PyTuple_GET_ITEM(l, 1));
    for(Py_ssize_t j = 0; j < L->nf; j++)
    { PyObject *fd = PyTuple_GET_ITEM(fields, j), *vals;
      rf_field *f = &L->f[j];
      long kind;
      if ( !PyTuple_Check(fd) || PyTuple_GET_SIZE(fd) != 3 || !PyUnicode_CheckExact(PyTuple_GET_ITEM(fd, 0))
	   || (kind = PyLong_AsLong(PyTuple_GET_ITEM(fd, 1))) < 0 || kind >= FK_N
	   || !PyTuple_Check(vals = PyTuple_GET_ITEM(fd, 2)) )
	goto bad;
      if ( PyTuple_GET_SIZE(vals) > RF_MAX_ENUM )
	goto beyond;
      if ( (kind == FK_ENUM) != ((f->nvalues = PyTuple_GET_SIZE(vals)) > 0) )
	goto bad;
      f->name = Py_NewRef(PyTuple_GET_ITEM(fd, 0));
      f->kind = (int)kind;
      for(Py_ssize_t k = 0; k < f->nvalues; k++)
      { if ( !PyUnicode_CheckExact(PyTuple_GET_ITEM(vals, k)) )
	  goto bad;
	f->values[k] = Py_NewRef(PyTuple_GET_ITEM(vals, k));
      }
    }
  }
  /* room for the header and the keys' order even when max_bytes is smaller
     (the frame is then declined by its size) */
  if ( !(RF_BUF = PyMem_RawMalloc((size_t)G.max_bytes + RF_HEAD + RF_MAX_FIELDS + 2)) )
  { PyErr_NoMemory();
    return -1;
  }
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  RF_N = (int)nt;			/* the frames are little-endian: the host's own order */
#else
  RF_N = 0;				/* no binary frames on another host (bridge.oneway.FRAMES says so) */
#endif
  return 0;

beyond:
  rf_clear();
  RF_N = 0;
  return 0;

bad:
  rf_clear();
  if ( !PyErr_Occurred() )
    PyErr_SetString(PyExc_ValueError, "bridge._oneway: init() layouts are not bridge.ringframe.LAYOUTS");
  return -1;
}

/* frame_encode(msg, seq) -> bytes or None; frame_decode(data) -> dict or None:
   the compiled codec alone, for tests/test_ringframe.py */
static PyObject *
frame_encode(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *r;
  (void)self;
  if ( nargs != 2 || !PyLong_CheckExact(args[1]) )
  { PyErr_SetString(PyExc_TypeError, "frame_encode(msg, seq: int)");
    return NULL;
  }
  if ( !(r = rf_encode(args[0], args[1])) )
    Py_RETURN_NONE;
  return r;
}

static PyObject *
frame_decode(PyObject *self, PyObject *data)
{ PyObject *r;
  (void)self;
  if ( !PyBytes_CheckExact(data) )
  { PyErr_SetString(PyExc_TypeError, "frame_decode(data: bytes)");
    return NULL;
  }
  if ( !(r = rf_decode(data)) )
    Py_RETURN_NONE;
  return r;
}

static PyObject *
frames_on(PyObject *self, PyObject *unused)
{ (void)self; (void)unused;
  return PyBool_FromLong(RF_N > 0);
}

/* bridge.schema.decode(data) when it takes its usual way: the message, else
   NULL, no exception set (bridge/_service_capi.h, svc_decode_usual, says
   why the check's entries are G.fast_received, copies of _FAST's) */
static PyObject *
decode_usual(PyObject *data)
{ if ( PyBytes_GET_SIZE(data) > 0 && PyBytes_AS_STRING(data)[0] == 0 )
    return rf_decode(data);		/* a binary frame (bridge/ringframe.py) */
  return svc_decode_usual(data, G.max_bytes, G.loads, G.fast_received, G.accept_spec, s_type);
}

/* bridge.schema.encode({**m, "seq": seq}) when it takes its usual way: the
   bytes (a new reference), else NULL, no exception set */
static PyObject *
encode_usual(PyObject *m, PyObject *seq, int binary)
{ PyObject *c, *data;

  if ( binary && (data = rf_encode(m, seq)) )
    return data;			/* the binary frame (the sender's `layout` is on) */
  if ( !(c = svc_checked_copy(m, seq, G.fast, G.accept_spec, s_type, s_seq)) )
    return NULL;
  data = svc_dumps_usual(c, G.dumps, G.max_bytes);
  Py_DECREF(c);
  return data;
}

/* -- receive --------------------------------------------------------------- */

/* what receive() holds; every pointer a strong reference or NULL */
typedef struct
{ PyObject *fr, *handlers, *attachable, *last_seq, *msg, *type, *seq, *attached, *passed, *handler;
  PyObject *envelope, *pending, *result;
  int known;				/* the peer's last seq is remembered */
} Recv;

static void
recv_clear(Recv *r)
{ Py_XDECREF(r->fr); Py_XDECREF(r->handlers); Py_XDECREF(r->attachable); Py_XDECREF(r->last_seq);
  Py_XDECREF(r->msg); Py_XDECREF(r->type); Py_XDECREF(r->seq); Py_XDECREF(r->attached);
  Py_XDECREF(r->passed); Py_XDECREF(r->handler); Py_XDECREF(r->envelope); Py_XDECREF(r->pending);
  Py_XDECREF(r->result);
}

/* the checks of Service._handle_oneway, in its order, none of which
   changes anything: 1 all passed (r filled for the dispatch), 0 decline */
static int
recv_check(PyObject *service, PyObject *frames, Recv *r)
{ PyObject *const *f;
  Py_ssize_t n, i, ip;

  if ( !PyList_CheckExact(frames) || (n = PyList_GET_SIZE(frames)) < 3 )
    return 0;
  /* the frames as they are now: the list is not ours, and handlers run later */
  if ( !(r->fr = PyList_AsTuple(frames)) )
    return 0;
  f = &PyTuple_GET_ITEM(r->fr, 0);
  for(i = 0; i < n; i++)
    if ( !PyBytes_CheckExact(f[i]) )
      return 0;
  /* the usual frames: [identity, ONEWAY, message] or [identity, ONEWAY, message, ATTACHED, ...] */
  if ( !svc_bytes_eq(f[1], G.oneway) || svc_bytes_eq(f[2], G.attached) || (n > 3 && !svc_bytes_eq(f[3], G.attached)) )
    return 0;
  if ( !svc_usual_schema_at(&AT[AT_SVC_SCHEMA], service, s_schema, G.schema) )
    return 0;
  if ( !(r->handlers = svc_dict_attr_at(&AT[AT_SVC_HANDLERS], service, s_handlers))
       || !(r->attachable = svc_dict_attr_at(&AT[AT_SVC_ATTACHABLE], service, s_attachable))
       || !(r->last_seq = svc_dict_attr_at(&AT[AT_SVC_LAST_SEQ], service, s_last_seq_map)) )
    return 0;
  if ( !(r->msg = decode_usual(f[2])) )
    return 0;
  r->type = PyDict_GetItemWithError(r->msg, s_type);	/* both there: accept_spec took the message */
  r->seq = PyDict_GetItemWithError(r->msg, s_seq);
  if ( !r->type || !r->seq || !PyLong_CheckExact(r->seq) )
  { PyErr_Clear();
    r->type = r->seq = NULL;
    return 0;
  }
  Py_INCREF(r->type);
  Py_INCREF(r->seq);
  if ( n > 4 )				/* extra frames: attached ones, then PASSED and passed ones */
  { Py_ssize_t na, np;
    for(ip = 4; ip < n && !svc_bytes_eq(f[ip], G.passed); ip++)
      ;
    na = ip - 4;
    np = ip < n ? n - ip - 1 : 0;
    if ( na + np > G.max_attached )
      return 0;
    if ( !(r->attached = PyList_New(0)) || !(r->passed = PyList_New(np)) )
    { PyErr_Clear();
      return 0;
    }
    for(i = 0; i < np; i++)
    { Py_INCREF(f[ip + 1 + i]);
      PyList_SET_ITEM(r->passed, i, f[ip + 1 + i]);
    }
    for(i = 4; i < ip; i++)
    { PyObject *a = decode_usual(f[i]);
      int rc = a ? PyList_Append(r->attached, a) : -1;
      Py_XDECREF(a);
      if ( rc < 0 )
      { PyErr_Clear();
	return 0;
      }
    }
    if ( na > 0 )			/* each of a type the message may carry (Service.on) */
    { PyObject *allowed = PyDict_GetItemWithError(r->attachable, r->type);
      int ok = 1;
      if ( !allowed || !PyFrozenSet_CheckExact(allowed) )
      { PyErr_Clear();
	return 0;
      }
      Py_INCREF(allowed);
      for(i = 0; i < na && ok; i++)
      { PyObject *at = PyDict_GetItemWithError(PyList_GET_ITEM(r->attached, i), s_type);
	ok = at != NULL && PyUnicode_CheckExact(at) && PySet_Contains(allowed, at) == 1;
      }
      Py_DECREF(allowed);
      PyErr_Clear();
      if ( !ok )
	return 0;
    }
  } else
  { r->attached = PyTuple_New(0);		/* Python's () for both */
    r->passed = PyTuple_New(0);
    if ( !r->attached || !r->passed )
    { PyErr_Clear();
      return 0;
    }
  }
  /* a handler for the type (else dispatch refuses it: `handlers.get(type)`
     None, which a handler registered as None is too) */
  if ( !(r->handler = svc_handler_for(r->handlers, r->type)) )
    return 0;
  /* the peer's seqs must grow (else refused) */
  return svc_seq_grows(r->last_seq, f[0], r->seq, &r->known);
}

/* Pending(envelope, seq, request_type, None, None, attached, True, passed),
   as its __init__ makes it (received_at = time.monotonic()), without the
   Python call when its eight slots were found */
static PyObject *
new_pending(PyObject *envelope, PyObject *seq, PyObject *type, PyObject *attached, PyObject *passed)
{ if ( !G.pending_slots )
  { PyObject *pa[8] = { envelope, seq, type, Py_None, Py_None, attached, Py_True, passed };
    return PyObject_Vectorcall(G.pending_type, pa, 8, NULL);
  }
  PyObject *v[P_SLOTS] = { envelope, seq, type, NULL, Py_None, attached, Py_True, passed };
  return svc_new_pending(G.pending_type, G.pending_off, v);
}

static PyObject *
receive(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ Recv r;
  PyObject *service, *peer;

  (void)self;
  if ( nargs != 2 )
  { PyErr_Format(PyExc_TypeError, "receive() takes 2 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was not called");
    return NULL;
  }
  service = args[0];
  memset(&r, 0, sizeof r);
  if ( !recv_check(service, args[1], &r) )
  { recv_clear(&r);
    DECLINE();
  }
  /* from here on it is this message's: remember the peer's seq (the oldest
     peer forgotten first), then Pending and the handler, as dispatch does */
  peer = PyTuple_GET_ITEM(r.fr, 0);
  if ( svc_remember_seq(r.last_seq, peer, r.seq, r.known, G.seq_memory) < 0 )
    goto error;
  if ( !(r.envelope = PyList_New(2)) )
    goto error;
  for(int i = 0; i < 2; i++)
  { PyObject *e = PyTuple_GET_ITEM(r.fr, i);
    Py_INCREF(e);
    PyList_SET_ITEM(r.envelope, i, e);
  }
  if ( !(r.pending = new_pending(r.envelope, r.seq, r.type, r.attached, r.passed)) )
    goto error;
  if ( svc_run_handler_at(&AT[AT_SVC_HANDLED], service, r.handler, r.msg, r.pending, G.defer, s_handler_failed,
			  s_handled, one, s_reply, &r.result) < 0 )
    goto error;
  recv_clear(&r);
  Py_RETURN_TRUE;

error:
  recv_clear(&r);
  return NULL;
}

/* -- send ------------------------------------------------------------------ */

/* append the frames of `ms` (an exact list or tuple: bytes as they are,
   dicts encoded with seq) to out: 1, or 0 to decline (no exception) */
static int
append_messages(PyObject *out, PyObject *ms, PyObject *seq, int binary)
{ Py_ssize_t n = PySequence_Fast_GET_SIZE(ms);

  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *m = PySequence_Fast_GET_ITEM(ms, i), *data;
    int rc;
    if ( PyBytes_CheckExact(m) )
    { Py_INCREF(m);
      data = m;
    } else
    { Py_INCREF(m);			/* the list is not ours: encode may run Python code */
      data = encode_usual(m, seq, binary);
      Py_DECREF(m);
      if ( !data )
	return 0;
    }
    rc = PyList_Append(out, data);
    Py_DECREF(data);
    if ( rc < 0 )
    { PyErr_Clear();
      return 0;
    }
    if ( PySequence_Fast_GET_SIZE(ms) != n )	/* changed under us: the Python path */
      return 0;
  }
  return 1;
}

static PyObject *
send(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ PyObject *sender, *first, *seq, *attach, *passed, *frames = NULL, *data = NULL, *sock = NULL, *und = NULL;
  void *handle;
  int rc, binary;

  (void)self;
  if ( nargs != 5 )
  { PyErr_Format(PyExc_TypeError, "send() takes 5 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was not called");
    return NULL;
  }
  sender = args[0]; first = args[1]; seq = args[2]; attach = args[3]; passed = args[4];
  if ( !G.zmq || !G.zmq->bound() || !PyLong_CheckExact(seq)
       || !(PyList_CheckExact(attach) || PyTuple_CheckExact(attach))
       || !(PyList_CheckExact(passed) || PyTuple_CheckExact(passed)) )
    DECLINE();
  if ( !svc_usual_schema_at(&AT[AT_SND_SCHEMA], sender, s_schema, G.schema) )
    DECLINE();
  { /* sender.layout: the ring's services agreed on binary frames (ring_frames) */
    PyObject *lay = RF_N ? phx_ga(&AT[AT_SND_LAYOUT], sender, s_layout) : NULL;
    if ( !lay )
      PyErr_Clear();
    binary = lay == Py_True;
    Py_XDECREF(lay);
  }
  if ( PyBytes_CheckExact(first) )
  { Py_INCREF(first);
    data = first;
  } else if ( !(data = encode_usual(first, seq, binary)) )
    DECLINE();
  if ( !(frames = PyList_New(0)) || PyList_Append(frames, G.oneway) < 0 || PyList_Append(frames, data) < 0 )
    goto decline;
  if ( PySequence_Fast_GET_SIZE(attach) || PySequence_Fast_GET_SIZE(passed) )
  { if ( PyList_Append(frames, G.attached) < 0 || !append_messages(frames, attach, seq, binary) )
      goto decline;
    if ( PySequence_Fast_GET_SIZE(passed) )
    { if ( PyList_Append(frames, G.passed) < 0 || !append_messages(frames, passed, seq, binary) )
	goto decline;
    }
  }
  /* everything made: send as wire.send_frames does (errors are pyzmq's) */
  if ( !(sock = phx_ga(&AT[AT_SND_SOCK], sender, s_sock)) || !(und = phx_ga(&AT[AT_SOCK_UNDERLYING], sock, s_underlying))
       || G.zmq->handle(und, &handle) < 0 )
    goto error;
  if ( G.zmq->send(handle, &PyList_GET_ITEM(frames, 0), PyList_GET_SIZE(frames), 1) < 0 )
    goto error;
  { /* if seq > self.last_seq: self.last_seq = seq */
    PyObject *last = phx_ga(&AT[AT_SND_LAST_SEQ], sender, s_last_seq);
    int gt;
    if ( !last )
      goto error;
    gt = PyObject_RichCompareBool(seq, last, Py_GT);
    Py_DECREF(last);
    if ( gt < 0 || (gt && phx_sa(&AT[AT_SND_LAST_SEQ_SET], sender, s_last_seq, seq) < 0) )
      goto error;
  }
  rc = 0;
  goto done;
decline:
  PyErr_Clear();
  rc = 1;
  goto done;
error:
  rc = -1;
done:
  Py_XDECREF(und);
  Py_XDECREF(sock);
  Py_XDECREF(data);
  Py_XDECREF(frames);
  if ( rc < 0 )
    return NULL;
  if ( rc > 0 )
    DECLINE();
  Py_RETURN_NONE;
}

/* -- init ------------------------------------------------------------------ */

static PyObject *
init(PyObject *self, PyObject *args, PyObject *kw)
{ static char *names[] = { "loads", "dumps", "accept_spec", "fast", "fast_received", "schema", "pending_type",
			   "defer", "oneway", "attached", "passed", "max_bytes", "max_attached", "seq_memory",
			   "zmqio_api", "layouts", "max_string", "max_list", NULL };
  PyObject *o[11], *cap, *layouts = NULL;
  Py_ssize_t mb, ma, sm, ms = 0, ml = 0;

  (void)self;
  if ( G.ready )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._oneway: init() was called already");
    return NULL;
  }
  if ( !PyArg_ParseTupleAndKeywords(args, kw, "OOOO!O!OOOSSSnnnO|O!nn:init", names, &o[0], &o[1],
				    &o[2], &PyDict_Type, &o[3], &PyDict_Type, &o[10], &o[4], &o[5], &o[6],
				    &o[7], &o[8], &o[9], &mb, &ma, &sm, &cap, &PyTuple_Type, &layouts, &ms, &ml) )
    return NULL;
  if ( mb < 0 || ma < 0 || sm < 1 || ms < 0 || ml < 0 )
  { PyErr_SetString(PyExc_ValueError, "bridge._oneway: init() limits must be positive");
    return NULL;
  }
  if ( cap != Py_None && !(G.zmq = PyCapsule_GetPointer(cap, ZMQIO_API_NAME)) )
    return NULL;
  for(int i = 0; i < 11; i++)
    Py_INCREF(o[i]);
  G.loads = o[0]; G.dumps = o[1]; G.accept_spec = o[2]; G.fast = o[3]; G.schema = o[4];
  G.pending_type = o[5]; G.defer = o[6]; G.oneway = o[7]; G.attached = o[8]; G.passed = o[9];
  G.fast_received = o[10];
  G.max_bytes = mb; G.max_attached = ma; G.seq_memory = sm;
  G.max_string = ms; G.max_list = ml;
  if ( layouts && rf_init(layouts) < 0 )
    return NULL;
  G.pending_slots = svc_find_pending_slots(G.pending_type, G.pending_off);
  G.ready = 1;
  Py_RETURN_NONE;
}

static PyObject *
pending_slots(PyObject *self, PyObject *unused)
{ (void)self; (void)unused;
  return PyBool_FromLong(G.pending_slots);
}

/* attr_cache(on=None): whether receive's and send's attribute sites are
   used (common/_attrcache.h); sets it when on is given; returns the setting
   before.  False: every read and write is PyObject_GetAttr / SetAttr, the
   reference the tests compare the sites with. */
static PyObject *
attr_cache(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ (void)self;
  return phx_attr_cache_switch(args, nargs);
}

static PyMethodDef methods[] = {
  {"attr_cache", (PyCFunction)(void (*)(void))attr_cache, METH_FASTCALL,
   "attr_cache(on=None) -> bool: receive and send read and write the services' attributes through their sites "
   "(common/_attrcache.h); sets it when on is given; returns the setting before"},
  {"init", (PyCFunction)(void (*)(void))init, METH_VARARGS | METH_KEYWORDS,
   "init(loads=, dumps=, accept_spec=, fast=, fast_received=, schema=, pending_type=, defer=, oneway=, attached=, passed=, "
   "max_bytes=, max_attached=, seq_memory=, zmqio_api=[, layouts=, max_string=, max_list=]): the objects receive and send use (once)"},
  {"pending_slots", pending_slots, METH_NOARGS,
   "pending_slots() -> bool: Pending is made without its __init__ (its eight slots found)"},
  {"frame_encode", (PyCFunction)(void (*)(void))frame_encode, METH_FASTCALL,
   "frame_encode(msg, seq) -> the binary frame of {**msg, 'seq': seq} (bytes), or None (not its layout's usual)"},
  {"frame_decode", frame_decode, METH_O,
   "frame_decode(data) -> the message of a binary frame (dict), or None (the Python path refuses it)"},
  {"frames_on", frames_on, METH_NOARGS,
   "frames_on() -> bool: init() was given the layouts (and the host is little-endian)"},
  {"receive", (PyCFunction)(void (*)(void))receive, METH_FASTCALL,
   "receive(service, frames) -> True (handled), or NotImplemented (nothing changed: the Python path)"},
  {"send", (PyCFunction)(void (*)(void))send, METH_FASTCALL,
   "send(sender, first, seq, attach, passed) -> None (sent), or NotImplemented (nothing sent)"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_oneway", "The lockstep ring's usual one-way message in one call each way.", -1,
  methods, NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__oneway(void)
{ static const svc_name in[] = {
    { &s_type, "type" }, { &s_seq, "seq" }, { &s_schema, "schema" }, { &s_handlers, "handlers" },
    { &s_attachable, "attachable" }, { &s_last_seq_map, "_last_seq" }, { &s_handled, "handled" },
    { &s_reply, "reply" }, { &s_handler_failed, "_handler_failed" }, { &s_sock, "sock" },
    { &s_underlying, "underlying" }, { &s_last_seq, "last_seq" }, { &s_layout, "layout" } };

  if ( svc_intern(in, sizeof in / sizeof in[0]) < 0 )
    return NULL;
  if ( !one && !(one = PyLong_FromLong(1)) )
    return NULL;
  return PyModule_Create(&module);
}


/* -- the decoded frame's dict ---------------------------------------------- */

/* per layout: the keys' order of the last frame decoded and the template
   of its dicts (common/_dictlayout.h), or NULL */
static struct
{ unsigned char order[RF_MAX_FIELDS + 2];
  PyObject *tmpl;
} RF_DICT[RF_MAX_TYPES];

/* rf_decode's dict of got[] (type 0, the fields 1..nf, seq nf + 1) with
   its keys in `order`, the frame's: a copy of the layout's template filled
   in when the order is the last frame's (the senders keep theirs), else
   made by insertion, and its template made for the next one.  A new
   reference, or NULL with the error set. */
static PyObject *
rf_dict(const rf_layout *L, const unsigned char *order, PyObject *const *got)
{ Py_ssize_t nk = L->nf + 2, kind = L - RF;
  PyObject *vals[RF_MAX_FIELDS + 2], *keys[RF_MAX_FIELDS + 2], *d = NULL;

  for(Py_ssize_t i = 0; i < nk; i++)
  { unsigned k = order[i];
    keys[i] = k == 0 ? s_type : (Py_ssize_t)k == nk - 1 ? s_seq : L->f[k - 1].name;
    vals[i] = got[k];
  }
  if ( RF_DICT[kind].tmpl && memcmp(RF_DICT[kind].order, order, (size_t)nk) == 0 )
  { PyObject *t = Py_NewRef(RF_DICT[kind].tmpl);	/* held: another thread may replace it */
    int rc = phx_dict_like(t, vals, nk, &d);
    Py_DECREF(t);
    if ( rc != 0 )
      return d;
  }
  if ( !(d = _PyDict_NewPresized(nk)) )
    return NULL;
  for(Py_ssize_t i = 0; i < nk; i++)
    if ( PyDict_SetItem(d, keys[i], vals[i]) < 0 )
    { Py_DECREF(d);
      return NULL;
    }
  if ( PHX_DICTLAYOUT )
  { PyObject *t = phx_dict_template(keys, nk);
    if ( !t )
    { Py_DECREF(d);
      return NULL;
    }
    memcpy(RF_DICT[kind].order, order, (size_t)nk);
    Py_XSETREF(RF_DICT[kind].tmpl, t);
  }
  return d;
}
