/*  zmq4pl.c -- a SWI-Prolog foreign library on libzmq.

    Part of the Phoenix local-area navigation project (Marco & Healey,
    AUV '96): the strategic level (SWI-Prolog) talks to the tactical level
    (Python) over ZeroMQ through this library.  The Prolog interface is
    bridge/prolog/zmq.pl, which documents every predicate; this file follows
    the structure of SWI-Prolog's packages/clib (socket.c, memfile.c).

    Design
    ------
    * Contexts and sockets are blobs (PL_blob_t) holding a pointer to a
      C structure with a magic number.  Blob atoms are garbage collected.
    * A socket registers its context's blob atom while it is open, so a
      context is never released while a socket uses it.
    * Release hooks (atom GC) never block: a socket is closed with linger 0
      (zmq_close() itself never blocks); a context is terminated by a
      detached helper thread, never by zmq_ctx_term() in the GC itself.
    * Contexts are created with ZMQ_BLOCKY = 0, so every socket starts with
      linger 0 and zmq_ctx_term() never waits for unsent messages.
    * A socket records the Prolog thread that created it; using it from
      another thread raises permission_error(use, zmq_socket, S) (libzmq
      sockets are not thread-safe).  A closed socket raises
      existence_error(zmq_socket, S).
    * Every wait (send under back-pressure, receive, poll) polls in slices
      of ZMQ4PL_SLICE_MS and calls PL_handle_signals() between slices, so
      Ctrl-C and thread_signal/2 interrupt it.
    * libzmq errors are raised as error(zmq_error(Name, Message), _) where
      Name is the lower-case errno symbol (eagain, efsm, eterm, einval, ...)
      and Message the zmq_strerror() text (a string).
    * Frames: on receive, encoding `octet` gives each frame as a string
      whose characters are its bytes (ISO Latin-1, so binary ROUTER
      identities survive); encoding `utf8` decodes every frame as UTF-8 and
      raises representation_error(utf8) if a frame is not valid UTF-8.  On
      send a frame is text (string, atom, code or char list) sent as bytes
      (every character must be < 256) or, wrapped as utf8(Text), encoded as
      UTF-8; bytes(Text) forces the byte form.
*/

#include <SWI-Prolog.h>
#include <SWI-Stream.h>
#include <zmq.h>
#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Ryu's shortest digits of a double (common/_shortest.h, tested there against
   David Gay's dtoa mode 0, which SWI-Prolog's float writer uses). */
#include "../../common/_shortest.h"

/** Length in milliseconds of one wait slice: the longest time a blocked
    send, receive or poll goes without checking for signals (Ctrl-C,
    thread_signal/2).  Shorter slices react faster and cost more wake-ups. */
#define ZMQ4PL_SLICE_MS 20

/** Frames held on the C stack before a send or receive allocates. */
#define ZMQ4PL_STATIC_FRAMES 8

/** Largest value accepted for ZMQ_LAST_ENDPOINT read-back, bytes. */
#define ZMQ4PL_ENDPOINT_MAX 1024

#define CTX_MAGIC  0x7a637478		/* "zctx" */
#define SOCK_MAGIC 0x7a736f63		/* "zsoc" */

typedef struct zctx
{ int		magic;			/* CTX_MAGIC */
  void	       *handle;			/* libzmq context, NULL when closed */
  int		nsockets;		/* open sockets (atomic) */
  atom_t	symbol;			/* the blob atom */
} zctx;

typedef struct zsock
{ int		magic;			/* SOCK_MAGIC */
  void	       *handle;			/* libzmq socket, NULL when closed */
  int		type;			/* ZMQ_REQ, ... */
  int		owner;			/* PL_thread_self() of the creator */
  zctx	       *ctx;			/* its context */
  atom_t	ctx_symbol;		/* registered while open */
  atom_t	symbol;			/* the blob atom */
} zsock;


		 /*******************************
		 *	       ERRORS		*
		 *******************************/

static const char *
errno_name(int e)
{ switch(e)
  { case EAGAIN:		return "eagain";
    case EINTR:			return "eintr";
    case EINVAL:		return "einval";
    case EFAULT:		return "efault";
    case ENOMEM:		return "enomem";
    case ENODEV:		return "enodev";
    case EMFILE:		return "emfile";
    case ENOENT:		return "enoent";
    case EACCES:		return "eacces";
    case ETIMEDOUT:		return "etimedout";
    case EPROTONOSUPPORT:	return "eprotonosupport";
    case EADDRINUSE:		return "eaddrinuse";
    case EADDRNOTAVAIL:		return "eaddrnotavail";
    case ECONNREFUSED:		return "econnrefused";
    case EHOSTUNREACH:		return "ehostunreach";
    case ENOTSOCK:		return "enotsock";
    case ENOTSUP:		return "enotsup";
    case EMSGSIZE:		return "emsgsize";
    case EFSM:			return "efsm";
    case ENOCOMPATPROTO:	return "enocompatproto";
    case ETERM:			return "eterm";
    case EMTHREAD:		return "emthread";
    default:			return "unknown";
  }
}

/* Raise error(zmq_error(Name, Message), context(Pred/Arity, _)) for the
   current zmq_errno().  Always returns FALSE. */
static int
zmq_raise(const char *pred, int arity)
{ int e = zmq_errno();
  term_t ex = PL_new_term_ref();

  if ( !ex ||
       !PL_unify_term(ex,
		      PL_FUNCTOR_CHARS, "error", 2,
		        PL_FUNCTOR_CHARS, "zmq_error", 2,
		          PL_CHARS, errno_name(e),
		          PL_STRING, zmq_strerror(e),
		        PL_FUNCTOR_CHARS, "context", 2,
		          PL_FUNCTOR_CHARS, "/", 2,
		            PL_CHARS, pred,
		            PL_INT, arity,
		          PL_VARIABLE) )
    return FALSE;
  return PL_raise_exception(ex);
}


		 /*******************************
		 *	   CONTEXT BLOB		*
		 *******************************/

static void *
ctx_reaper(void *data)
{ zctx *c = data;

  if ( c->handle )
    zmq_ctx_term(c->handle);
  free(c);
  return NULL;
}

static int
release_ctx(atom_t a)
{ zctx *c = *(zctx**)PL_blob_data(a, NULL, NULL);

  c->magic = 0;
  if ( c->handle )
  { pthread_t tid;			/* never block atom GC */
    pthread_attr_t attr;
    int rc;

    pthread_attr_init(&attr);
    pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    rc = pthread_create(&tid, &attr, ctx_reaper, c);
    pthread_attr_destroy(&attr);
    if ( rc != 0 )
      return TRUE;			/* cannot reap: leak, never block */
  } else
  { free(c);
  }
  return TRUE;
}

static int
compare_ptr(atom_t a, atom_t b)
{ void *pa = *(void**)PL_blob_data(a, NULL, NULL);
  void *pb = *(void**)PL_blob_data(b, NULL, NULL);

  return pa > pb ? 1 : pa < pb ? -1 : 0;
}

/* Both blob types print as <name>(address): <zmq_context>(0x...),
   <zmq_socket>(0x...). */
static int
write_blob(IOSTREAM *s, atom_t a, int flags)
{ PL_blob_t *type;
  void *p = *(void**)PL_blob_data(a, NULL, &type);
  (void)flags;

  Sfprintf(s, "<%s>(%p)", type->name, p);
  return TRUE;
}

static void
acquire_ctx(atom_t a)
{ zctx *c = *(zctx**)PL_blob_data(a, NULL, NULL);
  c->symbol = a;
}

static PL_blob_t ctx_blob =
{ PL_BLOB_MAGIC,
  PL_BLOB_UNIQUE,
  "zmq_context",
  release_ctx,
  compare_ptr,
  write_blob,
  acquire_ctx,
  NULL, NULL, 0,
  {NULL}, 0, 0, NULL, 0
};

static int
get_ctx(term_t t, zctx **cp)
{ void *data;
  PL_blob_t *type;

  if ( PL_get_blob(t, &data, NULL, &type) && type == &ctx_blob )
  { zctx *c = *(zctx**)data;

    if ( c->magic != CTX_MAGIC )
      return PL_existence_error("zmq_context", t);
    if ( !c->handle )
      return PL_existence_error("zmq_context", t);
    *cp = c;
    return TRUE;
  }
  return PL_type_error("zmq_context", t);
}

static foreign_t
pl_context_new(term_t t)
{ zctx *c = calloc(1, sizeof(*c));

  if ( !c )
    return PL_resource_error("memory");
  if ( !(c->handle = zmq_ctx_new()) )
  { free(c);
    return zmq_raise("zmq_context_new", 1);
  }
  zmq_ctx_set(c->handle, ZMQ_BLOCKY, 0);	/* default linger 0 */
  c->magic = CTX_MAGIC;
  if ( PL_unify_blob(t, &c, sizeof(c), &ctx_blob) )
    return TRUE;
  zmq_ctx_term(c->handle);		/* no sockets: does not wait */
  c->handle = NULL;
  return FALSE;				/* the blob (if any) frees c */
}

static foreign_t
pl_context_close(term_t t)
{ void *data;
  PL_blob_t *type;

  if ( PL_get_blob(t, &data, NULL, &type) && type == &ctx_blob )
  { zctx *c = *(zctx**)data;

    if ( c->magic != CTX_MAGIC || !c->handle )
      return TRUE;			/* closing twice is fine */
    if ( __atomic_load_n(&c->nsockets, __ATOMIC_SEQ_CST) > 0 )
      return PL_permission_error("close", "zmq_context", t);
    if ( zmq_ctx_term(c->handle) != 0 )
      return zmq_raise("zmq_context_close", 1);
    c->handle = NULL;
    return TRUE;
  }
  return PL_type_error("zmq_context", t);
}


		 /*******************************
		 *	    SOCKET BLOB		*
		 *******************************/

/* Close the libzmq socket of s, never blocking.  Used by explicit close
   (in the owner thread) and by the GC release hook (any thread, once the
   blob is unreachable: the full barrier makes the migration safe). */
static void
close_socket(zsock *s)
{ if ( s->handle )
  { int linger = 0;

    __sync_synchronize();
    zmq_setsockopt(s->handle, ZMQ_LINGER, &linger, sizeof(linger));
    zmq_close(s->handle);
    s->handle = NULL;
    __atomic_sub_fetch(&s->ctx->nsockets, 1, __ATOMIC_SEQ_CST);
    if ( s->ctx_symbol )
    { atom_t a = s->ctx_symbol;
      s->ctx_symbol = 0;
      PL_unregister_atom(a);
    }
  }
}

static int
release_socket(atom_t a)
{ zsock *s = *(zsock**)PL_blob_data(a, NULL, NULL);

  close_socket(s);
  s->magic = 0;
  free(s);
  return TRUE;
}

static void
acquire_socket(atom_t a)
{ zsock *s = *(zsock**)PL_blob_data(a, NULL, NULL);
  s->symbol = a;
}

static PL_blob_t socket_blob =
{ PL_BLOB_MAGIC,
  PL_BLOB_UNIQUE,
  "zmq_socket",
  release_socket,
  compare_ptr,
  write_blob,
  acquire_socket,
  NULL, NULL, 0,
  {NULL}, 0, 0, NULL, 0
};

/* Get an open socket owned by the calling thread. */
static int
get_socket(term_t t, zsock **sp)
{ void *data;
  PL_blob_t *type;

  if ( PL_get_blob(t, &data, NULL, &type) && type == &socket_blob )
  { zsock *s = *(zsock**)data;

    if ( s->magic != SOCK_MAGIC || !s->handle )
      return PL_existence_error("zmq_socket", t);
    if ( s->owner != PL_thread_self() )
      return PL_permission_error("use", "zmq_socket", t);
    *sp = s;
    return TRUE;
  }
  return PL_type_error("zmq_socket", t);
}

typedef struct { const char *name; int value; } name_value;

static const name_value socket_types[] =
{ { "req",    ZMQ_REQ },
  { "rep",    ZMQ_REP },
  { "dealer", ZMQ_DEALER },
  { "router", ZMQ_ROUTER },
  { "pub",    ZMQ_PUB },
  { "sub",    ZMQ_SUB },
  { "xpub",   ZMQ_XPUB },
  { "xsub",   ZMQ_XSUB },
  { "push",   ZMQ_PUSH },
  { "pull",   ZMQ_PULL },
  { "pair",   ZMQ_PAIR },
  { NULL, 0 }
};

static foreign_t
pl_socket_new(term_t tctx, term_t ttype, term_t tsock)
{ zctx *c = NULL;
  char *tname;
  const name_value *nv;
  zsock *s;

  if ( !get_ctx(tctx, &c) )
    return FALSE;
  if ( !PL_get_atom_chars(ttype, &tname) )
    return PL_type_error("atom", ttype);
  for(nv = socket_types; nv->name; nv++)
  { if ( strcmp(nv->name, tname) == 0 )
      break;
  }
  if ( !nv->name )
    return PL_domain_error("zmq_socket_type", ttype);

  if ( !(s = calloc(1, sizeof(*s))) )
    return PL_resource_error("memory");
  if ( !(s->handle = zmq_socket(c->handle, nv->value)) )
  { free(s);
    return zmq_raise("zmq_socket_new", 3);
  }
  s->magic = SOCK_MAGIC;
  s->type = nv->value;
  s->owner = PL_thread_self();
  s->ctx = c;
  s->ctx_symbol = c->symbol;
  PL_register_atom(c->symbol);		/* context lives while we do */
  __atomic_add_fetch(&c->nsockets, 1, __ATOMIC_SEQ_CST);

  if ( PL_unify_blob(tsock, &s, sizeof(s), &socket_blob) )
    return TRUE;
  close_socket(s);			/* the blob (if any) frees s */
  return FALSE;
}

static foreign_t
pl_socket_close(term_t t)
{ void *data;
  PL_blob_t *type;

  if ( PL_get_blob(t, &data, NULL, &type) && type == &socket_blob )
  { zsock *s = *(zsock**)data;

    if ( s->magic != SOCK_MAGIC || !s->handle )
      return TRUE;			/* closing twice is fine */
    if ( s->owner != PL_thread_self() )
      return PL_permission_error("close", "zmq_socket", t);
    close_socket(s);
    return TRUE;
  }
  return PL_type_error("zmq_socket", t);
}

/* zmq_socket_open(+S): true if S is a socket that is not closed. */
static foreign_t
pl_socket_is_open(term_t t)
{ void *data;
  PL_blob_t *type;

  if ( PL_get_blob(t, &data, NULL, &type) && type == &socket_blob )
  { zsock *s = *(zsock**)data;
    return s->magic == SOCK_MAGIC && s->handle != NULL;
  }
  return PL_type_error("zmq_socket", t);
}


		 /*******************************
		 *	      OPTIONS		*
		 *******************************/

static const name_value int_options[] =
{ { "linger",		   ZMQ_LINGER },
  { "sndhwm",		   ZMQ_SNDHWM },
  { "rcvhwm",		   ZMQ_RCVHWM },
  { "immediate",	   ZMQ_IMMEDIATE },
  { "req_relaxed",	   ZMQ_REQ_RELAXED },
  { "req_correlate",	   ZMQ_REQ_CORRELATE },
  { "router_mandatory",	   ZMQ_ROUTER_MANDATORY },
  { "reconnect_ivl",	   ZMQ_RECONNECT_IVL },
  { "reconnect_ivl_max",   ZMQ_RECONNECT_IVL_MAX },
  { "sndbuf",		   ZMQ_SNDBUF },
  { "rcvbuf",		   ZMQ_RCVBUF },
  { "conflate",		   ZMQ_CONFLATE },
  { "ipv6",		   ZMQ_IPV6 },
  { "type",		   ZMQ_TYPE },		/* read only */
  { "rcvmore",		   ZMQ_RCVMORE },	/* read only */
  { NULL, 0 }
};

static const name_value bytes_options[] =
{ { "subscribe",	   ZMQ_SUBSCRIBE },	/* write only */
  { "unsubscribe",	   ZMQ_UNSUBSCRIBE },	/* write only */
  { "routing_id",	   ZMQ_ROUTING_ID },
  { "last_endpoint",	   ZMQ_LAST_ENDPOINT },	/* read only */
  { NULL, 0 }
};

static const name_value *
lookup(const name_value *table, const char *name)
{ for(; table->name; table++)
  { if ( strcmp(table->name, name) == 0 )
      return table;
  }
  return NULL;
}

/* The socket and the option Name(Value) of zmq_setsockopt/2 and
   zmq_getsockopt/2: the open socket in *sp, Name in *name, Value in arg. */
static int
get_option(term_t tsock, term_t topt, zsock **sp, atom_t *name, term_t arg)
{ size_t arity;

  if ( !get_socket(tsock, sp) )
    return FALSE;
  if ( !PL_get_name_arity(topt, name, &arity) || arity != 1 )
    return PL_type_error("zmq_option", topt);
  _PL_get_arg(1, topt, arg);
  return TRUE;
}

/* zmq_setsockopt(+Socket, +Option): Option is Name(Value). */
static foreign_t
pl_setsockopt(term_t tsock, term_t topt)
{ zsock *s = NULL;
  atom_t name;
  const name_value *nv;
  term_t arg = PL_new_term_ref();

  if ( !get_option(tsock, topt, &s, &name, arg) )
    return FALSE;

  if ( (nv = lookup(int_options, PL_atom_chars(name))) )
  { int v, rc;

    if ( nv->value == ZMQ_TYPE || nv->value == ZMQ_RCVMORE )
      return PL_permission_error("set", "zmq_option", topt);
    if ( PL_is_atom(arg) )		/* true/false for boolean options */
    { int b;
      if ( !PL_get_bool_ex(arg, &b) )
	return FALSE;
      v = b;
    } else if ( !PL_get_integer_ex(arg, &v) )
      return FALSE;
    rc = zmq_setsockopt(s->handle, nv->value, &v, sizeof(v));
    return rc == 0 ? TRUE : zmq_raise("zmq_setsockopt", 2);
  }
  if ( (nv = lookup(bytes_options, PL_atom_chars(name))) )
  { char *data;
    size_t len;

    if ( nv->value == ZMQ_LAST_ENDPOINT )
      return PL_permission_error("set", "zmq_option", topt);
    if ( !PL_get_nchars(arg, &len, &data,
			CVT_ATOM|CVT_STRING|CVT_LIST|CVT_EXCEPTION|
			REP_ISO_LATIN_1) )
      return FALSE;
    if ( zmq_setsockopt(s->handle, nv->value, data, len) != 0 )
      return zmq_raise("zmq_setsockopt", 2);
    return TRUE;
  }
  return PL_domain_error("zmq_option", topt);
}

/* zmq_getsockopt(+Socket, ?Option): Option is Name(Value). */
static foreign_t
pl_getsockopt(term_t tsock, term_t topt)
{ zsock *s = NULL;
  atom_t name;
  const name_value *nv;
  term_t arg = PL_new_term_ref();

  if ( !get_option(tsock, topt, &s, &name, arg) )
    return FALSE;

  if ( (nv = lookup(int_options, PL_atom_chars(name))) )
  { int v;
    size_t len = sizeof(v);

    if ( zmq_getsockopt(s->handle, nv->value, &v, &len) != 0 )
      return zmq_raise("zmq_getsockopt", 2);
    return PL_unify_integer(arg, v);
  }
  if ( (nv = lookup(bytes_options, PL_atom_chars(name))) )
  { char buf[ZMQ4PL_ENDPOINT_MAX];
    size_t len = sizeof(buf);

    if ( nv->value == ZMQ_SUBSCRIBE || nv->value == ZMQ_UNSUBSCRIBE )
      return PL_permission_error("get", "zmq_option", topt);
    if ( zmq_getsockopt(s->handle, nv->value, buf, &len) != 0 )
      return zmq_raise("zmq_getsockopt", 2);
    if ( nv->value == ZMQ_LAST_ENDPOINT && len > 0 )
      len--;				/* drop the terminating NUL */
    return PL_unify_chars(arg, PL_STRING|REP_ISO_LATIN_1, len, buf);
  }
  return PL_domain_error("zmq_option", topt);
}


		 /*******************************
		 *	  BIND / CONNECT	*
		 *******************************/

static int
get_endpoint(term_t t, char **ep)
{ return PL_get_chars(t, ep, CVT_ATOM|CVT_STRING|CVT_LIST|CVT_EXCEPTION|
			     REP_UTF8|BUF_STACK);
}

/* zmq_bind(+Socket, +Endpoint, -Bound): Bound is the endpoint actually
   bound (ZMQ_LAST_ENDPOINT), e.g. tcp://127.0.0.1:41234 for tcp://...:* */
static foreign_t
pl_bind(term_t tsock, term_t tep, term_t tbound)
{ zsock *s = NULL;
  char *ep;
  char buf[ZMQ4PL_ENDPOINT_MAX];
  size_t len = sizeof(buf);

  if ( !get_socket(tsock, &s) || !get_endpoint(tep, &ep) )
    return FALSE;
  if ( zmq_bind(s->handle, ep) != 0 )
    return zmq_raise("zmq_bind", 3);
  if ( zmq_getsockopt(s->handle, ZMQ_LAST_ENDPOINT, buf, &len) != 0 )
    return zmq_raise("zmq_bind", 3);
  if ( len > 0 )
    len--;
  return PL_unify_chars(tbound, PL_STRING|REP_UTF8, len, buf);
}

static foreign_t
pl_connect(term_t tsock, term_t tep)
{ zsock *s = NULL;
  char *ep;

  if ( !get_socket(tsock, &s) || !get_endpoint(tep, &ep) )
    return FALSE;
  if ( zmq_connect(s->handle, ep) != 0 )
    return zmq_raise("zmq_connect", 2);
  return TRUE;
}

static foreign_t
pl_disconnect(term_t tsock, term_t tep)
{ zsock *s = NULL;
  char *ep;

  if ( !get_socket(tsock, &s) || !get_endpoint(tep, &ep) )
    return FALSE;
  if ( zmq_disconnect(s->handle, ep) != 0 )
    return zmq_raise("zmq_disconnect", 2);
  return TRUE;
}


		 /*******************************
		 *	       WAITING		*
		 *******************************/

static int64_t
now_ms(void)
{ struct timespec ts;

  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec*1000 + ts.tv_nsec/1000000;
}

/* Timeout: a non-negative integer (ms) or the atom `infinite` (-1). */
static int
get_timeout(term_t t, int64_t *ms)
{ atom_t a;

  if ( PL_get_atom(t, &a) )
  { if ( strcmp(PL_atom_chars(a), "infinite") == 0 )
    { *ms = -1;
      return TRUE;
    }
    return PL_domain_error("zmq_timeout", t);
  }
  if ( !PL_get_int64_ex(t, ms) )
    return FALSE;
  if ( *ms < 0 )
    return PL_domain_error("zmq_timeout", t);
  return TRUE;
}

/* Poll items for up to timeout_ms (-1: forever) in slices, handling
   signals between slices.  Returns the number of ready items (0 on
   timeout) or -1 with a pending Prolog exception. */
static int
wait_items(zmq_pollitem_t *items, int n, int64_t timeout_ms,
	   const char *pred, int arity)
{ int64_t deadline = timeout_ms < 0 ? 0 : now_ms() + timeout_ms;

  for(;;)
  { long slice = ZMQ4PL_SLICE_MS;
    int rc;

    if ( timeout_ms >= 0 )
    { int64_t left = deadline - now_ms();
      if ( left < 0 )
	left = 0;
      if ( left < slice )
	slice = (long)left;
    }
    rc = zmq_poll(items, n, slice);
    if ( rc > 0 )
      return rc;
    if ( rc < 0 && zmq_errno() != EINTR )
    { zmq_raise(pred, arity);
      return -1;
    }
    if ( PL_handle_signals() < 0 )
      return -1;
    if ( timeout_ms >= 0 && now_ms() >= deadline )
      return 0;
  }
}


		 /*******************************
		 *	       SENDING		*
		 *******************************/

/* Fill msg from one frame term: Text (bytes), bytes(Text) or utf8(Text). */
static int
frame_to_msg(term_t frame, zmq_msg_t *msg)
{ term_t text = frame;
  int rep = REP_ISO_LATIN_1;
  atom_t name;
  size_t arity, len;
  char *data;

  if ( PL_get_name_arity(frame, &name, &arity) && arity == 1 )
  { const char *n = PL_atom_chars(name);

    text = PL_new_term_ref();
    _PL_get_arg(1, frame, text);
    if ( strcmp(n, "utf8") == 0 )
      rep = REP_UTF8;
    else if ( strcmp(n, "bytes") != 0 )
      return PL_type_error("zmq_frame", frame);
  }
  if ( !PL_get_nchars(text, &len, &data,
		      CVT_ATOM|CVT_STRING|CVT_LIST|CVT_EXCEPTION|
		      rep|BUF_DISCARDABLE) )
    return FALSE;
  if ( zmq_msg_init_size(msg, len) != 0 )
    return zmq_raise("zmq_send_multipart", 3);
  memcpy(zmq_msg_data(msg), data, len);
  return TRUE;
}

/* zmq_send_multipart(+Socket, +Frames, +TimeoutMs) is semidet.
   Fails if the message could not be queued within TimeoutMs. */
static foreign_t
pl_send_multipart(term_t tsock, term_t tframes, term_t ttimeout)
{ zsock *s = NULL;
  int64_t timeout = 0;
  zmq_msg_t fixed[ZMQ4PL_STATIC_FRAMES];
  zmq_msg_t *msgs = fixed;
  size_t n = 0, cap = ZMQ4PL_STATIC_FRAMES, i;
  term_t tail = PL_copy_term_ref(tframes);
  term_t head = PL_new_term_ref();
  int rc = FALSE;

  if ( !get_socket(tsock, &s) || !get_timeout(ttimeout, &timeout) )
    return FALSE;

  while( PL_get_list(tail, head, tail) )	/* build every frame first */
  { if ( n == cap )
    { zmq_msg_t *m2 = malloc(2*cap*sizeof(*m2));
      if ( !m2 )
      { PL_resource_error("memory");
	goto out;
      }
      memcpy(m2, msgs, n*sizeof(*m2));
      if ( msgs != fixed )
	free(msgs);
      msgs = m2;
      cap *= 2;
    }
    if ( !frame_to_msg(head, &msgs[n]) )
      goto out;
    n++;
  }
  if ( !PL_get_nil(tail) )
  { PL_type_error("list", tframes);
    goto out;
  }
  if ( n == 0 )
  { PL_domain_error("non_empty_list", tframes);
    goto out;
  }

  for(i = 0; i < n; i++)
  { int flags = (i+1 < n ? ZMQ_SNDMORE : 0) | ZMQ_DONTWAIT;

    for(;;)
    { if ( zmq_msg_send(&msgs[i], s->handle, flags) >= 0 )
	break;
      if ( zmq_errno() == EAGAIN )
      { zmq_pollitem_t item = { s->handle, 0, ZMQ_POLLOUT, 0 };
	int ready = wait_items(&item, 1, timeout, "zmq_send_multipart", 3);

	if ( ready < 0 )
	  goto out;
	if ( ready == 0 )
	{ if ( i == 0 )
	    goto out;			/* nothing sent: fail (timeout) */
	  timeout = -1;			/* never leave a partial message */
	}
	continue;
      }
      if ( zmq_errno() == EINTR )
      { if ( PL_handle_signals() < 0 )
	  goto out;
	continue;
      }
      zmq_raise("zmq_send_multipart", 3);
      goto out;
    }
  }
  rc = TRUE;

out:
  for(i = 0; i < n; i++)
    zmq_msg_close(&msgs[i]);		/* no-op for sent messages */
  if ( msgs != fixed )
    free(msgs);
  return rc;
}


		 /*******************************
		 *	      RECEIVING		*
		 *******************************/

/* Strict UTF-8 check (no overlongs, no surrogates, <= U+10FFFF). */
static int
valid_utf8(const unsigned char *s, size_t len)
{ size_t i = 0;

  while( i < len )
  { unsigned c = s[i];
    size_t need;
    unsigned cp, min;

    if ( c < 0x80 ) { i++; continue; }
    else if ( (c & 0xe0) == 0xc0 ) { need = 1; cp = c & 0x1f; min = 0x80; }
    else if ( (c & 0xf0) == 0xe0 ) { need = 2; cp = c & 0x0f; min = 0x800; }
    else if ( (c & 0xf8) == 0xf0 ) { need = 3; cp = c & 0x07; min = 0x10000; }
    else return FALSE;
    if ( len - i <= need )
      return FALSE;
    for(size_t k = 1; k <= need; k++)
    { unsigned cc = s[i+k];
      if ( (cc & 0xc0) != 0x80 )
	return FALSE;
      cp = (cp << 6) | (cc & 0x3f);
    }
    if ( cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff) )
      return FALSE;
    i += need + 1;
  }
  return TRUE;
}

static int
get_encoding(term_t t, int *utf8)
{ char *s;

  if ( !PL_get_atom_chars(t, &s) )
    return PL_type_error("atom", t);
  if ( strcmp(s, "octet") == 0 )
    *utf8 = FALSE;
  else if ( strcmp(s, "utf8") == 0 )
    *utf8 = TRUE;
  else
    return PL_domain_error("zmq_encoding", t);
  return TRUE;
}

/* zmq_recv_multipart(+Socket, -Frames, +TimeoutMs, +Encoding) is semidet.
   Fails if no message arrives within TimeoutMs. */
static foreign_t
pl_recv_multipart(term_t tsock, term_t tframes, term_t ttimeout,
		  term_t tenc)
{ zsock *s = NULL;
  int64_t timeout = 0;
  int utf8 = FALSE;
  zmq_msg_t fixed[ZMQ4PL_STATIC_FRAMES];
  zmq_msg_t *msgs = fixed;
  size_t n = 0, cap = ZMQ4PL_STATIC_FRAMES, i;
  int rc = FALSE;

  if ( !get_socket(tsock, &s) || !get_timeout(ttimeout, &timeout) ||
       !get_encoding(tenc, &utf8) )
    return FALSE;

  for(;;)				/* wait for the first frame */
  { zmq_msg_init(&msgs[0]);
    if ( zmq_msg_recv(&msgs[0], s->handle, ZMQ_DONTWAIT) >= 0 )
      break;
    zmq_msg_close(&msgs[0]);
    if ( zmq_errno() == EAGAIN )
    { zmq_pollitem_t item = { s->handle, 0, ZMQ_POLLIN, 0 };
      int ready = wait_items(&item, 1, timeout, "zmq_recv_multipart", 4);

      if ( ready <= 0 )
	return FALSE;			/* timeout (fail) or exception */
      continue;
    }
    if ( zmq_errno() == EINTR )
    { if ( PL_handle_signals() < 0 )
	return FALSE;
      continue;
    }
    return zmq_raise("zmq_recv_multipart", 4);
  }
  n = 1;

  while( zmq_msg_more(&msgs[n-1]) )	/* the rest is already here */
  { if ( n == cap )
    { zmq_msg_t *m2 = malloc(2*cap*sizeof(*m2));
      if ( !m2 )
      { PL_resource_error("memory");
	goto out;			/* remaining parts: next recv */
      }
      memcpy(m2, msgs, n*sizeof(*m2));
      if ( msgs != fixed )
	free(msgs);
      msgs = m2;
      cap *= 2;
    }
    zmq_msg_init(&msgs[n]);
    if ( zmq_msg_recv(&msgs[n], s->handle, ZMQ_DONTWAIT) < 0 )
    { zmq_msg_close(&msgs[n]);
      zmq_raise("zmq_recv_multipart", 4);
      goto out;
    }
    n++;
  }

  if ( utf8 )
  { for(i = 0; i < n; i++)
    { if ( !valid_utf8(zmq_msg_data(&msgs[i]), zmq_msg_size(&msgs[i])) )
      { PL_representation_error("utf8");
	goto out;
      }
    }
  }

  { term_t tail = PL_copy_term_ref(tframes);
    term_t head = PL_new_term_ref();
    int flags = PL_STRING | (utf8 ? REP_UTF8 : REP_ISO_LATIN_1);

    for(i = 0; i < n; i++)
    { if ( !PL_unify_list(tail, head, tail) ||
	   !PL_unify_chars(head, flags, zmq_msg_size(&msgs[i]),
			   zmq_msg_data(&msgs[i])) )
	goto out;
    }
    rc = PL_unify_nil(tail);
  }

out:
  for(i = 0; i < n; i++)
    zmq_msg_close(&msgs[i]);
  if ( msgs != fixed )
    free(msgs);
  return rc;
}


		 /*******************************
		 *	       UTF-8		*
		 *******************************/

/* zmq_utf8_text(+Bytes, -Text) is det.
   Decode the byte string Bytes (characters < 256, e.g. an octet frame) as
   strict UTF-8; raise representation_error(utf8) if it is not UTF-8. */
static foreign_t
pl_utf8_text(term_t tbytes, term_t ttext)
{ char *data;
  size_t len;

  if ( !PL_get_nchars(tbytes, &len, &data,
		      CVT_ATOM|CVT_STRING|CVT_LIST|CVT_EXCEPTION|
		      REP_ISO_LATIN_1|BUF_STACK) )
    return FALSE;
  if ( !valid_utf8((const unsigned char*)data, len) )
    return PL_representation_error("utf8");
  return PL_unify_chars(ttext, PL_STRING|REP_UTF8, len, data);
}


		 /*******************************
		 *	   JSON (RFC 8259)	*
		 *******************************/

/* A strict JSON reader for message payloads, much cheaper than reading
   through a Prolog stream.  zmq_json_parse(+Bytes, -Term): Bytes is text
   whose characters are bytes (an octet frame), holding UTF-8 JSON.  Term:
   object -> dict with atom keys, array -> list, string -> string, integer
   -> integer (unbounded), other number -> float, true/false/null -> atoms.
   Refused, as error(syntax_error(json(Reason)), json_position(Offset)):
   invalid UTF-8, anything outside RFC 8259 (NaN, Infinity, leading zeros,
   "1.", raw control characters in strings, bad escapes, lone surrogates,
   trailing text), numbers beyond the float range, duplicate keys and
   nesting deeper than ZMQ4PL_JSON_MAX_DEPTH. */

/** Deepest nesting of arrays and objects accepted by zmq_json_parse/2. */
#define ZMQ4PL_JSON_MAX_DEPTH 64

typedef struct
{ const char *s;			/* input */
  size_t len;
  size_t i;				/* read position */
  const char *error;			/* reason, when failed */
  char *buf;				/* scratch for strings (malloc) */
  size_t bufsize;
} jreader;

static int
jfail(jreader *r, const char *why)
{ if ( !r->error )
    r->error = why;
  return FALSE;
}

static void
jws(jreader *r)
{ while( r->i < r->len )
  { char c = r->s[r->i];
    if ( c == ' ' || c == '\t' || c == '\n' || c == '\r' )
      r->i++;
    else
      break;
  }
}

static int
jbuf_put(jreader *r, size_t *n, const char *data, size_t k)
{ if ( *n + k > r->bufsize )
  { size_t nsize = r->bufsize ? 2*r->bufsize : 256;
    char *nb;
    while( nsize < *n + k )
      nsize *= 2;
    if ( !(nb = realloc(r->buf, nsize)) )
      return jfail(r, "out of memory");
    r->buf = nb;
    r->bufsize = nsize;
  }
  memcpy(r->buf + *n, data, k);
  *n += k;
  return TRUE;
}

static int
jhex4(jreader *r, unsigned *v)
{ unsigned x = 0;

  if ( r->len - r->i < 4 )
    return jfail(r, "short \\u escape");
  for(int k = 0; k < 4; k++)
  { char c = r->s[r->i++];
    x <<= 4;
    if ( c >= '0' && c <= '9' ) x |= c - '0';
    else if ( c >= 'a' && c <= 'f' ) x |= c - 'a' + 10;
    else if ( c >= 'A' && c <= 'F' ) x |= c - 'A' + 10;
    else return jfail(r, "bad \\u escape");
  }
  *v = x;
  return TRUE;
}

static int
jput_utf8(jreader *r, size_t *n, unsigned cp)
{ char out[4];
  size_t k;

  if ( cp < 0x80 ) { out[0] = (char)cp; k = 1; }
  else if ( cp < 0x800 )
  { out[0] = (char)(0xc0 | (cp >> 6));
    out[1] = (char)(0x80 | (cp & 0x3f)); k = 2;
  } else if ( cp < 0x10000 )
  { out[0] = (char)(0xe0 | (cp >> 12));
    out[1] = (char)(0x80 | ((cp >> 6) & 0x3f));
    out[2] = (char)(0x80 | (cp & 0x3f)); k = 3;
  } else
  { out[0] = (char)(0xf0 | (cp >> 18));
    out[1] = (char)(0x80 | ((cp >> 12) & 0x3f));
    out[2] = (char)(0x80 | ((cp >> 6) & 0x3f));
    out[3] = (char)(0x80 | (cp & 0x3f)); k = 4;
  }
  return jbuf_put(r, n, out, k);
}

/* Read a string (at the opening quote) into r->buf[0..*n). */
static int
jstring(jreader *r, size_t *n)
{ *n = 0;
  r->i++;				/* the opening quote */
  for(;;)
  { size_t start = r->i;

    while( r->i < r->len )		/* a run of plain bytes */
    { unsigned char c = (unsigned char)r->s[r->i];
      if ( c == '"' || c == '\\' || c < 0x20 )
	break;
      r->i++;
    }
    if ( r->i > start && !jbuf_put(r, n, r->s+start, r->i-start) )
      return FALSE;
    if ( r->i >= r->len )
      return jfail(r, "unterminated string");
    { unsigned char c = (unsigned char)r->s[r->i++];

      if ( c == '"' )
	return TRUE;
      if ( c < 0x20 )
	return jfail(r, "control character in string");
      if ( r->i >= r->len )		/* c is '\\' */
	return jfail(r, "unterminated string");
      c = (unsigned char)r->s[r->i++];
      switch(c)
      { case '"':  if ( !jbuf_put(r, n, "\"", 1) ) return FALSE; break;
	case '\\': if ( !jbuf_put(r, n, "\\", 1) ) return FALSE; break;
	case '/':  if ( !jbuf_put(r, n, "/", 1) ) return FALSE; break;
	case 'b':  if ( !jbuf_put(r, n, "\b", 1) ) return FALSE; break;
	case 'f':  if ( !jbuf_put(r, n, "\f", 1) ) return FALSE; break;
	case 'n':  if ( !jbuf_put(r, n, "\n", 1) ) return FALSE; break;
	case 'r':  if ( !jbuf_put(r, n, "\r", 1) ) return FALSE; break;
	case 't':  if ( !jbuf_put(r, n, "\t", 1) ) return FALSE; break;
	case 'u':
	{ unsigned cp, lo;
	  if ( !jhex4(r, &cp) )
	    return FALSE;
	  if ( cp >= 0xdc00 && cp <= 0xdfff )
	    return jfail(r, "lone UTF-16 surrogate");
	  if ( cp >= 0xd800 && cp <= 0xdbff )
	  { if ( r->len - r->i < 6 || r->s[r->i] != '\\' || r->s[r->i+1] != 'u' )
	      return jfail(r, "lone UTF-16 surrogate");
	    r->i += 2;
	    if ( !jhex4(r, &lo) )
	      return FALSE;
	    if ( lo < 0xdc00 || lo > 0xdfff )
	      return jfail(r, "lone UTF-16 surrogate");
	    cp = 0x10000 + ((cp - 0xd800) << 10) + (lo - 0xdc00);
	  }
	  if ( !jput_utf8(r, n, cp) )
	    return FALSE;
	  break;
	}
	default:
	  return jfail(r, "bad escape in string");
      }
    }
  }
}

static int
jdigits(jreader *r)
{ size_t start = r->i;
  while( r->i < r->len && r->s[r->i] >= '0' && r->s[r->i] <= '9' )
    r->i++;
  return r->i > start;
}

static int
jnumber(jreader *r, term_t t)
{ size_t start = r->i;
  int integral = TRUE;
  char tmp[64];
  char *text = tmp;
  size_t n;
  int rc;

  if ( r->s[r->i] == '-' )
    r->i++;
  if ( r->i < r->len && r->s[r->i] == '0' )
  { r->i++;
    if ( r->i < r->len && r->s[r->i] >= '0' && r->s[r->i] <= '9' )
      return jfail(r, "leading zero in number");
  } else if ( !jdigits(r) )
    return jfail(r, "illegal number");
  if ( r->i < r->len && r->s[r->i] == '.' )
  { r->i++;
    integral = FALSE;
    if ( !jdigits(r) )
      return jfail(r, "illegal number");
  }
  if ( r->i < r->len && (r->s[r->i] == 'e' || r->s[r->i] == 'E') )
  { r->i++;
    integral = FALSE;
    if ( r->i < r->len && (r->s[r->i] == '+' || r->s[r->i] == '-') )
      r->i++;
    if ( !jdigits(r) )
      return jfail(r, "illegal number");
  }
  n = r->i - start;
  if ( n >= sizeof(tmp) && !(text = malloc(n+1)) )
    return jfail(r, "out of memory");
  memcpy(text, r->s+start, n);
  text[n] = 0;
  if ( integral )
  { char *end;
    long long v;
    errno = 0;
    v = strtoll(text, &end, 10);
    if ( errno == 0 )
      rc = PL_put_int64(t, (int64_t)v);
    else				/* unbounded integer: digits only */
      rc = PL_chars_to_term(text, t);
  } else
  { double d = strtod(text, NULL);
    if ( d > 1.7976931348623157e308 || d < -1.7976931348623157e308 )
      rc = jfail(r, "number out of the float range");
    else
      rc = PL_put_float(t, d);
  }
  if ( text != tmp )
    free(text);
  return rc ? TRUE : jfail(r, "cannot represent number");
}

static int jvalue(jreader *r, term_t t, int depth);

static int
jliteral(jreader *r, const char *word, atom_t *a)
{ size_t k = strlen(word);
  if ( r->len - r->i >= k && memcmp(r->s+r->i, word, k) == 0 )
  { r->i += k;
    *a = PL_new_atom(word);
    return TRUE;
  }
  return jfail(r, "illegal json");
}

static int
jarray(jreader *r, term_t t, int depth)
{ size_t n = 0, cap = 0;
  term_t *elems = NULL;
  int rc = FALSE;

  r->i++;				/* [ */
  jws(r);
  if ( r->i < r->len && r->s[r->i] == ']' )
  { r->i++;
    return PL_put_nil(t);
  }
  for(;;)
  { term_t e = PL_new_term_ref();
    if ( !e )
      goto out;
    if ( n == cap )
    { size_t nc = cap ? 2*cap : 16;
      term_t *ne = realloc(elems, nc*sizeof(*ne));
      if ( !ne ) { jfail(r, "out of memory"); goto out; }
      elems = ne; cap = nc;
    }
    elems[n++] = e;
    if ( !jvalue(r, e, depth+1) )
      goto out;
    jws(r);
    if ( r->i < r->len && r->s[r->i] == ',' ) { r->i++; continue; }
    if ( r->i < r->len && r->s[r->i] == ']' ) { r->i++; break; }
    jfail(r, "expected , or ] in array");
    goto out;
  }
  if ( !PL_put_nil(t) )
    goto out;
  while( n > 0 )
  { if ( !PL_cons_list(t, elems[--n], t) )
      goto out;
  }
  rc = TRUE;
out:
  free(elems);
  return rc;
}

static int
jobject(jreader *r, term_t t, int depth)
{ atom_t *keys = NULL;
  term_t values = 0;
  size_t n = 0, cap = 0, i;
  int rc = FALSE;
  term_t *vals = NULL;

  r->i++;				/* { */
  jws(r);
  if ( r->i < r->len && r->s[r->i] == '}' )
  { r->i++;
    return PL_put_dict(t, 0, 0, NULL, 0);
  }
  for(;;)
  { size_t klen;
    jws(r);
    if ( r->i >= r->len || r->s[r->i] != '"' )
    { jfail(r, "expected a string key in object");
      goto out;
    }
    if ( !jstring(r, &klen) )
      goto out;
    if ( n == cap )
    { size_t nc = cap ? 2*cap : 16;
      atom_t *nk = realloc(keys, nc*sizeof(*nk));
      term_t *nv;
      if ( !nk ) { jfail(r, "out of memory"); goto out; }
      keys = nk;
      if ( !(nv = realloc(vals, nc*sizeof(*nv))) )
      { jfail(r, "out of memory"); goto out; }
      vals = nv;
      cap = nc;
    }
    keys[n] = PL_new_atom_mbchars(REP_UTF8, klen, r->buf);
    if ( !(vals[n] = PL_new_term_ref()) )
      goto out_n1;
    for(i = 0; i < n; i++)
    { if ( keys[i] == keys[n] )
      { jfail(r, "duplicate key in object");
	goto out_n1;
      }
    }
    n++;
    jws(r);
    if ( r->i >= r->len || r->s[r->i] != ':' )
    { jfail(r, "expected : in object");
      goto out;
    }
    r->i++;
    if ( !jvalue(r, vals[n-1], depth+1) )
      goto out;
    jws(r);
    if ( r->i < r->len && r->s[r->i] == ',' ) { r->i++; continue; }
    if ( r->i < r->len && r->s[r->i] == '}' ) { r->i++; break; }
    jfail(r, "expected , or } in object");
    goto out;
  }
  /* PL_put_dict() wants the values in consecutive term references */
  if ( !(values = PL_new_term_refs(n)) )
    goto out;
  for(i = 0; i < n; i++)
  { if ( !PL_put_term(values+i, vals[i]) )
      goto out;
  }
  if ( !PL_put_dict(t, 0, n, keys, values) )
  { jfail(r, "duplicate key in object");
    goto out;
  }
  rc = TRUE;
  goto out;

out_n1:
  PL_unregister_atom(keys[n]);
out:
  for(i = 0; i < n; i++)
    PL_unregister_atom(keys[i]);
  free(keys);
  free(vals);
  return rc;
}

static int
jvalue(jreader *r, term_t t, int depth)
{ atom_t a;

  if ( depth >= ZMQ4PL_JSON_MAX_DEPTH )
    return jfail(r, "nesting too deep");
  jws(r);
  if ( r->i >= r->len )
    return jfail(r, "unexpected end of text");
  switch(r->s[r->i])
  { case '{': return jobject(r, t, depth);
    case '[': return jarray(r, t, depth);
    case '"':
    { size_t n;
      if ( !jstring(r, &n) )
	return FALSE;
      return PL_put_chars(t, PL_STRING|REP_UTF8, n, r->buf ? r->buf : "")
	? TRUE : jfail(r, "cannot make string");
    }
    case 't':
      if ( !jliteral(r, "true", &a) ) return FALSE;
      break;
    case 'f':
      if ( !jliteral(r, "false", &a) ) return FALSE;
      break;
    case 'n':
      if ( !jliteral(r, "null", &a) ) return FALSE;
      break;
    default:
    { char c = r->s[r->i];
      if ( c == '-' || (c >= '0' && c <= '9') )
	return jnumber(r, t);
      return jfail(r, "illegal json");
    }
  }
  { int rc = PL_put_atom(t, a);
    PL_unregister_atom(a);
    return rc;
  }
}

static foreign_t
pl_json_parse(term_t tbytes, term_t tterm)
{ char *data;
  size_t len;
  jreader r = {0};
  term_t t = 0;
  int rc;

  if ( !PL_get_nchars(tbytes, &len, &data,
		      CVT_ATOM|CVT_STRING|CVT_LIST|CVT_EXCEPTION|
		      REP_ISO_LATIN_1|BUF_STACK) )
    return FALSE;
  r.s = data;
  r.len = len;
  if ( !valid_utf8((const unsigned char*)data, len) )
    r.error = "not UTF-8";
  else if ( !(t = PL_new_term_ref()) )
    return FALSE;
  else if ( jvalue(&r, t, 0) )
  { jws(&r);
    if ( r.i < r.len )
      jfail(&r, "text after the value");
  }
  free(r.buf);
  if ( r.error )
  { term_t ex;
    if ( PL_exception(0) )
      PL_clear_exception();
    if ( !(ex = PL_new_term_ref()) ||
	 !PL_unify_term(ex,
			PL_FUNCTOR_CHARS, "error", 2,
			  PL_FUNCTOR_CHARS, "syntax_error", 1,
			    PL_FUNCTOR_CHARS, "json", 1,
			      PL_CHARS, r.error,
			  PL_FUNCTOR_CHARS, "json_position", 1,
			    PL_INT64, (int64_t)r.i) )
      return FALSE;
    return PL_raise_exception(ex);
  }
  rc = PL_unify(tterm, t);
  return rc;
}


		 /*******************************
		 *		POLL		*
		 *******************************/

		 /*******************************
		 *	   FLOAT TEXT		*
		 *******************************/

/* the text itself: common/_shortest.h's phx_write_swi (Ryu's digits laid
   out as write/2 lays them out) */

static atom_t ATOM_float_format;

/* zmq_float_text(+Float, -Text) is semidet.
   Text (a string) is what write/2 writes for Float, a finite float, unless
   the flag float_format is set to something other than '' (SWI-Prolog
   9.0.4 has no such flag by default); fails otherwise (an integer, a
   non-finite float, a user's float_format), so that the caller writes it
   the Prolog way. */
static foreign_t
pl_float_text(term_t tf, term_t ttext)
{ double x;
  atom_t fmt;
  char buf[40];

  if ( !PL_is_float(tf) || !PL_get_float(tf, &x) )
    return FALSE;
  if ( x != x || x > 1.7976931348623157e308 || x < -1.7976931348623157e308 )
    return FALSE;
  if ( PL_current_prolog_flag(ATOM_float_format, PL_ATOM, &fmt) &&
       PL_atom_chars(fmt)[0] != '\0' )
    return FALSE;			/* a user's float_format: not ours */
  char *end = phx_write_swi(buf, x);
  return PL_unify_chars(ttext, PL_STRING, (size_t)(end - buf), buf);
}


		 /*******************************
		 *	  USUAL MESSAGES	*
		 *******************************/

/* The usual message of a type encoded, and received, in one call each:
   what bridge/prolog/schema.pl's Prolog usual paths do (encode_usual/2;
   zmq_json_parse/2 and decode_usual/2), for the message whose every value
   is already in the form the message carries.  Both are semidet and fail,
   having bound nothing, for anything else (a missing, extra or repeated
   key, an int in a float field, an atom in a string field, a big integer,
   a value beyond the limits, a float_format flag of the user's, text that
   is not such a message): schema.pl then takes its Prolog paths, whose
   errors name what is wrong.

   The types' plans are registered when schema.pl reads
   bridge/schema.json (zmq_usual_plans/1), all at once: a plan is the term
     zplan(NKeys, Type, MaxBytes, MaxString, MaxList, Fields)
   NKeys the type's keys with type and seq, Fields a list of
   f(Name, Kind, Values) in schema order, Kind one of float, int, bool,
   string, enum, float_list and Values the enum's atoms ([] otherwise).
   The plans registered replace all those registered before (a schema read
   again: a type it no longer has, or whose names are no longer ASCII, is
   no longer taken here).  A replaced set is kept, never freed, since
   another thread may be reading it; the plans' atoms are registered. */

enum { K_FLOAT, K_INT, K_BOOL, K_STRING, K_ENUM, K_FLOAT_LIST };

static atom_t ATOM_float, ATOM_int, ATOM_bool, ATOM_string, ATOM_enum,
	      ATOM_float_list, ATOM_true, ATOM_false, ATOM_type, ATOM_seq;
static functor_t FUNCTOR_f3, FUNCTOR_zplan6;

typedef struct
{ atom_t	name;
  const char   *text;			/* the name's text (printable ASCII) */
  size_t	len;
  int		kind;			/* K_* */
  size_t	nvalues;		/* an enum's values */
  atom_t       *values;
} zfield;

typedef struct zplan
{ atom_t	type;
  const char   *text;			/* the type's text (printable ASCII) */
  size_t	len;
  int64_t	max_bytes, max_string, max_list;
  size_t	nfields;
  zfield       *fields;
  struct zplan *next;
} zplan;

typedef struct zplanset
{ zplan	       *first;			/* the plans, a list by next */
  struct zplanset *older;		/* the set this one replaced */
} zplanset;

static zplanset *usual_plans;		/* the current set; read without a lock */
static pthread_mutex_t plans_mutex = PTHREAD_MUTEX_INITIALIZER;

/* the text of an atom of printable ASCII (a schema's type, key or enum
   name); FALSE for any other */
static int
ascii_atom(atom_t a, const char **s, size_t *len)
{ size_t i;

  if ( !(*s = PL_atom_nchars(a, len)) )
    return FALSE;
  for(i = 0; i < *len; i++)
  { unsigned char c = (unsigned char)(*s)[i];
    if ( c < 0x20 || c > 0x7e || c == '"' || c == '\\' )
      return FALSE;
  }
  return TRUE;
}

static int
get_arg_atom(size_t n, term_t t, term_t x, atom_t *a)
{ return PL_get_arg(n, t, x) && PL_get_atom_ex(x, a);
}

static int
get_arg_int64(size_t n, term_t t, term_t x, int64_t *i)
{ return PL_get_arg(n, t, x) && PL_get_int64_ex(x, i);
}

static void
plan_free(zplan *p)
{ size_t i;

  if ( p->fields )
  { for(i = 0; i < p->nfields; i++)
      free(p->fields[i].values);
    free(p->fields);
  }
  free(p);
}

/* the plan of the term tplan: TRUE with *pp the plan, or NULL when a name
   is not printable ASCII (without " and \) or an enum's value is not an
   atom (that type takes the Prolog way); FALSE with an exception for a
   term that is not a plan */
static int
usual_plan(term_t tplan, zplan **pp)
{ term_t fields = PL_new_term_ref(), f = PL_new_term_ref(),
	 x = PL_new_term_ref(), vt = PL_new_term_ref(), v = PL_new_term_ref();
  atom_t kind;
  size_t n = 0, i;
  int64_t nkeys;
  zplan *p;
  int ascii;

  *pp = NULL;
  if ( !PL_is_functor(tplan, FUNCTOR_zplan6) )
    return PL_domain_error("zmq_usual_plan", tplan);
  if ( !(p = calloc(1, sizeof *p)) )
    return PL_resource_error("memory");
  if ( !get_arg_int64(1, tplan, x, &nkeys) || !get_arg_atom(2, tplan, x, &p->type) ||
       !get_arg_int64(3, tplan, x, &p->max_bytes) || !get_arg_int64(4, tplan, x, &p->max_string) ||
       !get_arg_int64(5, tplan, x, &p->max_list) || !PL_get_arg(6, tplan, fields) ||
       PL_skip_list(fields, 0, &n) != PL_LIST || (int64_t)n + 2 != nkeys ||
       !(p->fields = calloc(n ? n : 1, sizeof *p->fields)) )
    goto bad;
  p->nfields = n;
  ascii = ascii_atom(p->type, &p->text, &p->len);
  for(i = 0; i < n && PL_get_list(fields, f, fields); i++)
  { zfield *z = &p->fields[i];
    size_t nv = 0, k;

    if ( !PL_is_functor(f, FUNCTOR_f3) ||
	 !get_arg_atom(1, f, x, &z->name) || !get_arg_atom(2, f, x, &kind) ||
	 !PL_get_arg(3, f, vt) || PL_skip_list(vt, 0, &nv) != PL_LIST )
      goto bad;
    ascii = ascii && ascii_atom(z->name, &z->text, &z->len);
    if ( kind == ATOM_float ) z->kind = K_FLOAT;
    else if ( kind == ATOM_int ) z->kind = K_INT;
    else if ( kind == ATOM_bool ) z->kind = K_BOOL;
    else if ( kind == ATOM_string ) z->kind = K_STRING;
    else if ( kind == ATOM_enum ) z->kind = K_ENUM;
    else if ( kind == ATOM_float_list ) z->kind = K_FLOAT_LIST;
    else goto bad;
    if ( nv && !(z->values = calloc(nv, sizeof *z->values)) )
      goto bad;
    z->nvalues = nv;
    for(k = 0; k < nv && PL_get_list(vt, v, vt); k++)
    { const char *vs;
      size_t vl;
      ascii = ascii && PL_get_atom(v, &z->values[k]) &&	/* else no message */
	      ascii_atom(z->values[k], &vs, &vl);		/* is usual */
    }
  }
  if ( ascii )
    *pp = p;
  else
    plan_free(p);			/* the Prolog way for this type */
  return TRUE;

bad:
  plan_free(p);
  return PL_exception(0) ? FALSE : PL_domain_error("zmq_usual_plan", tplan);
}

/* zmq_usual_plans(+Plans) is det: register the list Plans (see above),
   replacing the plans registered before. */
static foreign_t
pl_usual_plans(term_t tplans)
{ term_t tail = PL_copy_term_ref(tplans), head = PL_new_term_ref();
  zplanset *set;
  zplan *p, **last;
  size_t n;

  switch(PL_skip_list(tplans, 0, &n))
  { case PL_LIST: break;
    case PL_PARTIAL_LIST: return PL_instantiation_error(tplans);
    default: return PL_type_error("list", tplans);
  }
  if ( !(set = calloc(1, sizeof *set)) )
    return PL_resource_error("memory");
  last = &set->first;
  while( PL_get_list(tail, head, tail) )
  { if ( !usual_plan(head, &p) )
    { while( (p = set->first) )
      { set->first = p->next;
	plan_free(p);
      }
      free(set);
      return FALSE;
    }
    if ( p )
    { *last = p;
      last = &p->next;
    }
  }
  for(p = set->first; p; p = p->next)
  { PL_register_atom(p->type);
    for(size_t i = 0; i < p->nfields; i++)
    { PL_register_atom(p->fields[i].name);
      for(size_t k = 0; k < p->fields[i].nvalues; k++)
	PL_register_atom(p->fields[i].values[k]);
    }
  }
  pthread_mutex_lock(&plans_mutex);
  set->older = usual_plans;
  __atomic_store_n(&usual_plans, set, __ATOMIC_RELEASE);
  pthread_mutex_unlock(&plans_mutex);
  return TRUE;
}

static const zplan *
plans_now(void)
{ const zplanset *set = __atomic_load_n(&usual_plans, __ATOMIC_ACQUIRE);

  return set ? set->first : NULL;
}

static const zplan *
plan_of_type(atom_t type)
{ const zplan *p;

  for(p = plans_now(); p; p = p->next)
  { if ( p->type == type )
      return p;
  }
  return NULL;
}

static const zplan *
plan_of_text(const char *s, size_t len)
{ const zplan *p;

  for(p = plans_now(); p; p = p->next)
  { if ( p->len == len && memcmp(p->text, s, len) == 0 )
      return p;
  }
  return NULL;
}

static int
enum_value(const zfield *z, atom_t a)
{ size_t k;

  for(k = 0; k < z->nvalues; k++)
  { if ( z->values[k] == a )
      return TRUE;
  }
  return FALSE;
}

static int
finite(double x)
{ return x == x && x <= 1.7976931348623157e308 && x >= -1.7976931348623157e308;
}

/* -- encode ---------------------------------------------------------- */

typedef struct
{ char  *s;				/* the text, s == fixed or malloc'd */
  size_t len, cap;
  int    oom;				/* set when growing failed */
  char   fixed[1024];
} zbuf;

static void
zb_init(zbuf *b)
{ b->s = b->fixed;
  b->len = 0;
  b->cap = sizeof b->fixed;
  b->oom = FALSE;
}

static void
zb_free(zbuf *b)
{ if ( b->s != b->fixed )
    free(b->s);
}

/* room for n more bytes at b->s + b->len */
static int
zb_room(zbuf *b, size_t n)
{ if ( b->len + n > b->cap )
  { size_t nc = b->cap;
    char *ns;
    while( nc < b->len + n )
      nc *= 2;
    if ( !(ns = b->s == b->fixed ? malloc(nc) : realloc(b->s, nc)) )
    { b->oom = TRUE;
      return FALSE;
    }
    if ( b->s == b->fixed )
      memcpy(ns, b->fixed, b->len);
    b->s = ns;
    b->cap = nc;
  }
  return TRUE;
}

static int
zb_put(zbuf *b, const char *s, size_t n)
{ if ( !zb_room(b, n) )
    return FALSE;
  memcpy(b->s + b->len, s, n);
  b->len += n;
  return TRUE;
}

static int
zb_putc(zbuf *b, char c)
{ if ( !zb_room(b, 1) )
    return FALSE;
  b->s[b->len++] = c;
  return TRUE;
}

/* a non-negative integer in decimal */
static int
zb_uint(zbuf *b, uint64_t v)
{ char d[24];
  int n = 0;

  do { d[n++] = (char)('0' + v % 10); v /= 10; } while( v );
  if ( !zb_room(b, (size_t)n) )
    return FALSE;
  while( n )
    b->s[b->len++] = d[--n];
  return TRUE;
}

/* an integer within 64 bits in decimal */
static int
zb_int(zbuf *b, term_t t)
{ int64_t i;

  if ( !PL_is_integer(t) || !PL_get_int64(t, &i) )
    return FALSE;
  if ( i < 0 )
    return zb_putc(b, '-') && zb_uint(b, (uint64_t)0 - (uint64_t)i);
  return zb_uint(b, (uint64_t)i);
}

/* a finite float as write/2 writes it (zmq_float_text/2's text) */
static int
zb_float(zbuf *b, term_t t)
{ double x;

  if ( !PL_is_float(t) || !PL_get_float(t, &x) || !finite(x) || !zb_room(b, 40) )
    return FALSE;
  b->len = (size_t)(phx_write_swi(b->s + b->len, x) - b->s);
  return TRUE;
}

static int
zb_hex4(zbuf *b, unsigned c)
{ static const char hex[] = "0123456789abcdef";
  char u[6] = { '\\', 'u', hex[(c>>12)&0xf], hex[(c>>8)&0xf], hex[(c>>4)&0xf], hex[c&0xf] };

  return zb_put(b, u, 6);
}

/* a string of at most max characters, quoted and escaped as schema.pl's
   json_escape/2 escapes it: ", \, newline, tab and return by their
   escapes, other printable ASCII as it is, every other character as
   \uXXXX (lower-case hex; above U+FFFF a UTF-16 surrogate pair) */
static int
zb_string(zbuf *b, term_t t, int64_t max)
{ size_t len, i;
  pl_wchar_t *w;

  if ( !PL_is_string(t) || !PL_get_wchars(t, &len, &w, CVT_STRING|BUF_STACK) ||
       (int64_t)len > max || !zb_putc(b, '"') )
    return FALSE;
  for(i = 0; i < len; i++)
  { unsigned c = (unsigned)w[i];
    int ok;

    switch(c)
    { case '"':  ok = zb_put(b, "\\\"", 2); break;
      case '\\': ok = zb_put(b, "\\\\", 2); break;
      case '\n': ok = zb_put(b, "\\n", 2); break;
      case '\t': ok = zb_put(b, "\\t", 2); break;
      case '\r': ok = zb_put(b, "\\r", 2); break;
      default:
	if ( c >= 0x20 && c <= 0x7e )
	  ok = zb_putc(b, (char)c);
	else if ( c > 0xffff )
	  ok = zb_hex4(b, 0xd800 + ((c - 0x10000) >> 10)) &&
	       zb_hex4(b, 0xdc00 + ((c - 0x10000) & 0x3ff));
	else
	  ok = zb_hex4(b, c);
    }
    if ( !ok )
      return FALSE;
  }
  return zb_putc(b, '"');
}

/* a list of at most max finite floats.  With b, written as [x,y,...]
   (each as write/2 writes it) */
static int
float_list(zbuf *b, term_t t, int64_t max)
{ term_t tail = PL_copy_term_ref(t), head = PL_new_term_ref();
  int64_t n = 0;
  double x;

  if ( b && !zb_putc(b, '[') )
    return FALSE;
  while( PL_get_list(tail, head, tail) )
  { if ( ++n > max )
      return FALSE;
    if ( b )
    { if ( (n > 1 && !zb_putc(b, ',')) || !zb_float(b, head) )
	return FALSE;
    } else if ( !PL_is_float(head) || !PL_get_float(head, &x) || !finite(x) )
      return FALSE;
  }
  if ( !PL_get_nil(tail) )
    return FALSE;
  return b ? zb_putc(b, ']') : TRUE;
}

/* TRUE when t is a dict of exactly n keys (a dict is the compound
   dict(Tag, V1, K1, ...)) */
static int
dict_of(term_t t, size_t n)
{ atom_t name;
  size_t arity;

  return PL_is_dict(t) && PL_get_name_arity(t, &name, &arity) && arity == 2*n + 1;
}

/* zmq_json_usual(+Dict, -Bytes) is semidet.
   Bytes is schema.pl's usual encoding of Dict, the usual message of its
   type: {"type":"T","seq":N, then ,"Name":Value for each field in schema
   order}, at most the schema's max_message_bytes long. */
static foreign_t
pl_json_usual(term_t tdict, term_t tbytes)
{ const zplan *p;
  zbuf b;
  term_t v = PL_new_term_ref();
  atom_t type, a, fmt;
  int64_t seq;
  size_t i;
  int rc = FALSE;

  if ( !PL_is_dict(tdict) || !PL_get_dict_key(ATOM_type, tdict, v) || !PL_get_atom(v, &type) ||
       !(p = plan_of_type(type)) || !dict_of(tdict, p->nfields + 2) ||
       !PL_get_dict_key(ATOM_seq, tdict, v) || !PL_is_integer(v) || !PL_get_int64(v, &seq) || seq < 0 )
    return FALSE;
  if ( PL_current_prolog_flag(ATOM_float_format, PL_ATOM, &fmt) &&
       PL_atom_chars(fmt)[0] != '\0' )
    return FALSE;			/* a user's float_format: the Prolog way */
  zb_init(&b);
  if ( !zb_put(&b, "{\"type\":\"", 9) || !zb_put(&b, p->text, p->len) ||
       !zb_put(&b, "\",\"seq\":", 8) || !zb_uint(&b, (uint64_t)seq) )
    goto out;
  for(i = 0; i < p->nfields; i++)
  { const zfield *z = &p->fields[i];
    int ok;

    if ( !zb_put(&b, ",\"", 2) || !zb_put(&b, z->text, z->len) || !zb_put(&b, "\":", 2) ||
	 !PL_get_dict_key(z->name, tdict, v) )
      goto out;
    switch(z->kind)
    { case K_FLOAT:  ok = zb_float(&b, v); break;
      case K_INT:    ok = zb_int(&b, v); break;
      case K_BOOL:   ok = PL_get_atom(v, &a) && (a == ATOM_true || a == ATOM_false) &&
			  zb_put(&b, a == ATOM_true ? "true" : "false", a == ATOM_true ? 4 : 5);
		     break;
      case K_ENUM:
      { const char *s;
	size_t len;
	ok = PL_get_atom(v, &a) && enum_value(z, a) && (s = PL_atom_nchars(a, &len)) &&
	     zb_putc(&b, '"') && zb_put(&b, s, len) && zb_putc(&b, '"');
	break;
      }
      case K_STRING: ok = zb_string(&b, v, p->max_string); break;
      default:	     ok = float_list(&b, v, p->max_list);
    }
    if ( !ok )
      goto out;
  }
  if ( !zb_putc(&b, '}') || (int64_t)b.len > p->max_bytes )
    goto out;
  rc = PL_unify_chars(tbytes, PL_STRING, b.len, b.s);
out:
  zb_free(&b);
  if ( b.oom && !rc )
    return PL_resource_error("memory");
  return rc;
}

/* -- receive --------------------------------------------------------- */

/* zmq_json_usual_decode(+Bytes, -Dict) is semidet.
   Bytes (text whose characters are bytes, as an octet frame gives them)
   is the JSON of a usual message: one object (whitespace around it), UTF-8,
   exactly the keys of its type, each once, the type a string naming a
   registered type, seq a non-negative integer within 64 bits, every field
   valid as it came.  Dict is what zmq_json_parse/2 and schema.pl's
   decode_usual/2 make of it: type the atom, each enum value the atom of
   its string, every other value as zmq_json_parse/2 reads it. */

#define USUAL_MAX_KEYS 64

static foreign_t
pl_json_usual_decode(term_t tbytes, term_t tdict)
{ char *data;
  size_t len, n = 0, i, k;
  jreader r = {0};
  zbuf kt;				/* the keys' texts, one after another */
  size_t koff[USUAL_MAX_KEYS+1];
  term_t vals, out = 0;
  atom_t keys[USUAL_MAX_KEYS];
  term_t dvals = 0;
  const zplan *p = NULL;
  int rc = FALSE;

  if ( !PL_get_nchars(tbytes, &len, &data, CVT_STRING|REP_ISO_LATIN_1|BUF_STACK) ||
       !valid_utf8((const unsigned char*)data, len) ||
       !(vals = PL_new_term_refs(USUAL_MAX_KEYS)) )
    return FALSE;
  r.s = data;
  r.len = len;
  zb_init(&kt);
  koff[0] = 0;
  jws(&r);
  if ( r.i >= r.len || r.s[r.i] != '{' )
    goto out;
  r.i++;
  jws(&r);
  if ( r.i < r.len && r.s[r.i] == '}' )
    goto out;				/* {}: no type */
  for(;;)
  { size_t klen;

    jws(&r);
    if ( n == USUAL_MAX_KEYS || r.i >= r.len || r.s[r.i] != '"' || !jstring(&r, &klen) ||
	 !zb_put(&kt, r.buf ? r.buf : "", klen) )
      goto out;
    koff[n+1] = kt.len;
    for(i = 0; i < n; i++)		/* a repeated key */
    { if ( koff[i+1] - koff[i] == klen && memcmp(kt.s + koff[i], kt.s + koff[n], klen) == 0 )
	goto out;
    }
    jws(&r);
    if ( r.i >= r.len || r.s[r.i] != ':' )
      goto out;
    r.i++;
    if ( !jvalue(&r, vals+n, 1) )
      goto out;
    n++;
    jws(&r);
    if ( r.i < r.len && r.s[r.i] == ',' ) { r.i++; continue; }
    if ( r.i < r.len && r.s[r.i] == '}' ) { r.i++; break; }
    goto out;
  }
  jws(&r);
  if ( r.i < r.len )
    goto out;				/* text after the object */
  /* the type, then every key of its plan */
  for(i = 0; i < n; i++)
  { if ( koff[i+1] - koff[i] == 4 && memcmp(kt.s + koff[i], "type", 4) == 0 )
    { size_t tl;
      char *ts;
      if ( PL_is_string(vals+i) && PL_get_nchars(vals+i, &tl, &ts, CVT_STRING|REP_UTF8|BUF_STACK) )
	p = plan_of_text(ts, tl);
      break;
    }
  }
  if ( !p || n != p->nfields + 2 || !(dvals = PL_new_term_refs(n)) || !(out = PL_new_term_ref()) )
    goto out;
  for(k = 0; k < n; k++)		/* k: 0 type, 1 seq, 2.. the fields */
  { const char *name = k == 0 ? "type" : k == 1 ? "seq" : p->fields[k-2].text;
    size_t nlen = k == 0 ? 4 : k == 1 ? 3 : p->fields[k-2].len;
    term_t x;
    atom_t a;
    double d;
    int ok;

    for(i = 0; i < n; i++)
    { if ( koff[i+1] - koff[i] == nlen && memcmp(kt.s + koff[i], name, nlen) == 0 )
	break;
    }
    if ( i == n )
      goto out;				/* a key of the type is missing */
    x = vals+i;
    if ( k == 0 )
    { keys[0] = ATOM_type;
      PL_put_atom(dvals, p->type);
      continue;
    }
    if ( k == 1 )
    { int64_t seq;
      keys[1] = ATOM_seq;
      if ( !PL_is_integer(x) || !PL_get_int64(x, &seq) || seq < 0 || !PL_put_term(dvals+1, x) )
	goto out;
      continue;
    }
    const zfield *z = &p->fields[k-2];
    keys[k] = z->name;
    switch(z->kind)
    { case K_FLOAT:  ok = PL_is_float(x) && PL_get_float(x, &d) && finite(d); break;
      case K_INT:    ok = PL_is_integer(x); break;
      case K_BOOL:   ok = PL_get_atom(x, &a) && (a == ATOM_true || a == ATOM_false); break;
      case K_STRING:
      { size_t sl;
	pl_wchar_t *w;
	ok = PL_is_string(x) && PL_get_wchars(x, &sl, &w, CVT_STRING|BUF_STACK) &&
	     (int64_t)sl <= p->max_string;
	break;
      }
      case K_ENUM:
      { size_t sl;
	char *s;
	ok = PL_is_string(x) && PL_get_nchars(x, &sl, &s, CVT_STRING|REP_UTF8|BUF_STACK);
	if ( ok )
	{ a = PL_new_atom_mbchars(REP_UTF8, sl, s);
	  ok = enum_value(z, a);	/* the plan's atom: registered */
	  PL_unregister_atom(a);
	  if ( ok )
	    PL_put_atom(x, a);
	}
	break;
      }
      default:	     ok = float_list(NULL, x, p->max_list);
    }
    if ( !ok || !PL_put_term(dvals+k, x) )
      goto out;
  }
  rc = PL_put_dict(out, 0, n, keys, dvals) && PL_unify(tdict, out);
out:
  free(r.buf);
  zb_free(&kt);
  if ( PL_exception(0) && !rc )
  { if ( r.error || kt.oom )		/* the parser's or the buffer's: not an error here */
      PL_clear_exception();
    else
      return FALSE;
  }
  if ( kt.oom && !rc )
    return PL_resource_error("memory");
  return rc;
}


/* zmq_poll_readable(+Sockets, +TimeoutMs, -Readable) is det.
   Readable is the sublist of Sockets with a message waiting; [] if
   none became readable within TimeoutMs. */
static foreign_t
pl_poll_readable(term_t tlist, term_t ttimeout, term_t tready)
{ int64_t timeout;
  zmq_pollitem_t fixed[ZMQ4PL_STATIC_FRAMES];
  zmq_pollitem_t *items = fixed;
  size_t n = 0, cap = ZMQ4PL_STATIC_FRAMES, i;
  term_t tail = PL_copy_term_ref(tlist);
  term_t head = PL_new_term_ref();
  int rc = FALSE, ready;

  if ( !get_timeout(ttimeout, &timeout) )
    return FALSE;
  while( PL_get_list(tail, head, tail) )
  { zsock *s;

    if ( !get_socket(head, &s) )
      goto out;
    if ( n == cap )
    { zmq_pollitem_t *i2 = malloc(2*cap*sizeof(*i2));
      if ( !i2 )
      { PL_resource_error("memory");
	goto out;
      }
      memcpy(i2, items, n*sizeof(*i2));
      if ( items != fixed )
	free(items);
      items = i2;
      cap *= 2;
    }
    items[n].socket = s->handle;
    items[n].fd = 0;
    items[n].events = ZMQ_POLLIN;
    items[n].revents = 0;
    n++;
  }
  if ( !PL_get_nil(tail) )
  { PL_type_error("list", tlist);
    goto out;
  }

  ready = wait_items(items, (int)n, timeout, "zmq_poll_readable", 3);
  if ( ready < 0 )
    goto out;

  { term_t out = PL_copy_term_ref(tready);
    term_t h = PL_new_term_ref();

    tail = PL_copy_term_ref(tlist);
    for(i = 0; i < n; i++)
    { if ( !PL_get_list(tail, head, tail) )
	goto out;
      if ( ready > 0 && (items[i].revents & ZMQ_POLLIN) )
      { if ( !PL_unify_list(out, h, out) || !PL_unify(h, head) )
	  goto out;
      }
    }
    rc = PL_unify_nil(out);
  }

out:
  if ( items != fixed )
    free(items);
  return rc;
}


		 /*******************************
		 *	      VERSION		*
		 *******************************/

static foreign_t
pl_zmq_version(term_t major, term_t minor, term_t patch)
{ int a, b, c;

  zmq_version(&a, &b, &c);
  return PL_unify_integer(major, a) &&
	 PL_unify_integer(minor, b) &&
	 PL_unify_integer(patch, c);
}


		 /*******************************
		 *	      INSTALL		*
		 *******************************/

install_t
install_zmq4pl(void)
{ ATOM_float_format = PL_new_atom("float_format");
  ATOM_float = PL_new_atom("float");
  ATOM_int = PL_new_atom("int");
  ATOM_bool = PL_new_atom("bool");
  ATOM_string = PL_new_atom("string");
  ATOM_enum = PL_new_atom("enum");
  ATOM_float_list = PL_new_atom("float_list");
  ATOM_true = PL_new_atom("true");
  ATOM_false = PL_new_atom("false");
  ATOM_type = PL_new_atom("type");
  ATOM_seq = PL_new_atom("seq");
  FUNCTOR_f3 = PL_new_functor(PL_new_atom("f"), 3);
  FUNCTOR_zplan6 = PL_new_functor(PL_new_atom("zplan"), 6);
  PL_register_foreign("zmq_context_new",     1, pl_context_new,     0);
  PL_register_foreign("zmq_context_close",   1, pl_context_close,   0);
  PL_register_foreign("zmq_socket_new",      3, pl_socket_new,      0);
  PL_register_foreign("zmq_socket_close",    1, pl_socket_close,    0);
  PL_register_foreign("zmq_socket_is_open",  1, pl_socket_is_open,  0);
  PL_register_foreign("zmq_setsockopt",      2, pl_setsockopt,      0);
  PL_register_foreign("zmq_getsockopt",      2, pl_getsockopt,      0);
  PL_register_foreign("zmq_bind",            3, pl_bind,            0);
  PL_register_foreign("zmq_connect",         2, pl_connect,         0);
  PL_register_foreign("zmq_disconnect",      2, pl_disconnect,      0);
  PL_register_foreign("zmq_send_multipart",  3, pl_send_multipart,  0);
  PL_register_foreign("zmq_recv_multipart",  4, pl_recv_multipart,  0);
  PL_register_foreign("zmq_poll_readable",   3, pl_poll_readable,   0);
  PL_register_foreign("zmq_float_text",      2, pl_float_text,      0);
  PL_register_foreign("zmq_version",         3, pl_zmq_version,     0);
  PL_register_foreign("zmq_utf8_text",       2, pl_utf8_text,       0);
  PL_register_foreign("zmq_json_parse",      2, pl_json_parse,      0);
  PL_register_foreign("zmq_usual_plans",     1, pl_usual_plans,     0);
  PL_register_foreign("zmq_json_usual",      2, pl_json_usual,      0);
  PL_register_foreign("zmq_json_usual_decode", 2, pl_json_usual_decode, 0);
}
