/*  bridge/_zmqio.c: the bridge's multipart send and receive, each in one call.

    bridge/wire.py sends and receives every frame of a message with pyzmq's
    compiled socket methods, one Python call per frame; a receive also makes a
    zmq.Frame per frame to learn whether more follow.  A lockstep tick moves
    some 34 frames (its four messages with their routing envelopes and
    attached messages), so that per-frame layer is a sizeable part of a
    service's own CPU per tick (docs/PERFORMANCE.md 15.svc has the counts).
    These functions do the same libzmq calls for a whole message at once:

      recv_frames(handle) -> list of bytes
          every frame of the message waiting on the socket (ZMQ_DONTWAIT,
          as wire.recv_frames: the caller knows one is waiting)
      send_frames(handle, frames, flags) -> None or NotImplemented
          every frame, ZMQ_SNDMORE on all but the last, `flags` (0 or
          ZMQ_DONTWAIT) on each, as wire.send_frames / send_parts;
          NotImplemented (nothing sent) when a frame is not bytes: the
          caller sends it through pyzmq instead

    `handle` is the socket's libzmq handle (pyzmq's Socket.underlying; 0 for
    a closed socket, refused with ENOTSOCK as pyzmq refuses it).  A libzmq
    error raises the exception that error(errno) returns (bridge/wire.py
    gives pyzmq's own, zmq.error._check_rc's: zmq.Again for EAGAIN, ...), at
    the same frame as pyzmq's per-frame loop would.  A send that may block
    (flags 0) releases the GIL; a call interrupted by a signal (EINTR) is
    made again, as pyzmq does.

    libzmq is the one pyzmq loaded (its path found by bridge/wire.py and
    passed to init(path, error)); its functions are looked up with dlsym, so
    no libzmq headers or link are needed.  zmq_msg_t is declared with
    libzmq's layout: 64 bytes, aligned as a pointer.
*/

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <dlfcn.h>
#include <errno.h>
#include <stddef.h>

#define ZMQ_DONTWAIT 1
#define ZMQ_SNDMORE 2

typedef union { unsigned char _[64]; void *align_p; double align_d; long long align_ll; } zmq_msg_t;

static int (*p_msg_init)(zmq_msg_t *);
static int (*p_msg_close)(zmq_msg_t *);
static int (*p_msg_recv)(zmq_msg_t *, void *, int);
static void *(*p_msg_data)(zmq_msg_t *);
static size_t (*p_msg_size)(const zmq_msg_t *);
static int (*p_msg_more)(const zmq_msg_t *);
static int (*p_send)(void *, const void *, size_t, int);
static int (*p_errno)(void);

static PyObject *error_factory;		/* error(errno) -> exception instance */

static PyObject *
raise_errno(int err)
{ PyObject *exc = error_factory ? PyObject_CallFunction(error_factory, "i", err) : NULL;

  if ( exc )
  { PyErr_SetObject((PyObject *)Py_TYPE(exc), exc);
    Py_DECREF(exc);
  } else if ( !PyErr_Occurred() )
    PyErr_Format(PyExc_OSError, "libzmq error %d", err);
  return NULL;
}

static int
get_handle(PyObject *arg, void **handle)
{ size_t h = PyLong_AsSize_t(arg);

  if ( h == (size_t)-1 && PyErr_Occurred() )
    return 0;
  if ( !p_send )
  { PyErr_SetString(PyExc_RuntimeError, "bridge._zmqio: init() was not called");
    return 0;
  }
  if ( h == 0 )				/* a closed socket */
  { raise_errno(ENOTSOCK);
    return 0;
  }
  *handle = (void *)h;
  return 1;
}

static PyObject *
init(PyObject *self, PyObject *args)
{ const char *path;
  PyObject *factory;
  void *lib;

  (void)self;
  if ( !PyArg_ParseTuple(args, "sO", &path, &factory) )
    return NULL;
  lib = dlopen(path, RTLD_NOW | RTLD_NOLOAD);	/* the one already loaded */
  if ( !lib )
  { PyErr_Format(PyExc_ImportError, "bridge._zmqio: %s is not loaded", path);
    return NULL;
  }
#define SYM(var, name) \
  if ( !(*(void **)&var = dlsym(lib, name)) ) \
  { PyErr_Format(PyExc_ImportError, "bridge._zmqio: %s has no %s", path, name); \
    return NULL; \
  }
  SYM(p_msg_init, "zmq_msg_init");
  SYM(p_msg_close, "zmq_msg_close");
  SYM(p_msg_recv, "zmq_msg_recv");
  SYM(p_msg_data, "zmq_msg_data");
  SYM(p_msg_size, "zmq_msg_size");
  SYM(p_msg_more, "zmq_msg_more");
  SYM(p_errno, "zmq_errno");
  SYM(p_send, "zmq_send");
#undef SYM
  Py_XDECREF(error_factory);
  Py_INCREF(factory);
  error_factory = factory;
  Py_RETURN_NONE;
}

static PyObject *
recv_frames(PyObject *self, PyObject *arg)
{ void *sock;
  PyObject *out;
  zmq_msg_t msg;
  int more = 1;

  (void)self;
  if ( !get_handle(arg, &sock) )
    return NULL;
  if ( !(out = PyList_New(0)) )
    return NULL;
  while ( more )
  { PyObject *b;

    p_msg_init(&msg);
    while ( p_msg_recv(&msg, sock, ZMQ_DONTWAIT) < 0 )
    { int err = p_errno();

      if ( err == EINTR )		/* interrupted: again, as pyzmq does */
	continue;
      p_msg_close(&msg);
      Py_DECREF(out);
      return raise_errno(err);
    }
    b = PyBytes_FromStringAndSize((const char *)p_msg_data(&msg), (Py_ssize_t)p_msg_size(&msg));
    more = p_msg_more(&msg);
    p_msg_close(&msg);
    if ( !b || PyList_Append(out, b) < 0 )
    { Py_XDECREF(b);
      Py_DECREF(out);
      return NULL;
    }
    Py_DECREF(b);
  }
  return out;
}

static PyObject *
send_frames(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{ void *sock;
  PyObject *frames;
  Py_ssize_t n;
  int flags;

  (void)self;
  if ( nargs != 3 )
  { PyErr_Format(PyExc_TypeError, "send_frames() takes 3 arguments, got %zd", nargs);
    return NULL;
  }
  if ( !get_handle(args[0], &sock) )
    return NULL;
  frames = args[1];
  if ( !PyList_CheckExact(frames) )
    Py_RETURN_NOTIMPLEMENTED;
  flags = PyLong_AsLong(args[2]) == 0 ? 0 : ZMQ_DONTWAIT;
  if ( PyErr_Occurred() )
    return NULL;
  n = PyList_GET_SIZE(frames);
  for(Py_ssize_t i = 0; i < n; i++)		/* all bytes, or pyzmq sends them */
  { if ( !PyBytes_CheckExact(PyList_GET_ITEM(frames, i)) )
      Py_RETURN_NOTIMPLEMENTED;
  }
  for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *f = PyList_GET_ITEM(frames, i);
    const char *data = PyBytes_AS_STRING(f);
    size_t size = (size_t)PyBytes_GET_SIZE(f);
    int fl = flags | (i < n - 1 ? ZMQ_SNDMORE : 0);
    int rc, err;

    for(;;)
    { if ( fl & ZMQ_DONTWAIT )
      { rc = p_send(sock, data, size, fl);
	err = rc < 0 ? p_errno() : 0;
      } else			/* may block: let other threads run */
      { Py_BEGIN_ALLOW_THREADS
	rc = p_send(sock, data, size, fl);
	err = rc < 0 ? p_errno() : 0;
	Py_END_ALLOW_THREADS
      }
      if ( rc >= 0 )
	break;
      if ( err != EINTR )		/* interrupted: again, as pyzmq does */
	return raise_errno(err);
    }
  }
  Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
  {"init", init, METH_VARARGS, "init(libzmq_path, error): bind to the libzmq pyzmq loaded"},
  {"recv_frames", recv_frames, METH_O, "recv_frames(handle) -> list of bytes (a waiting message)"},
  {"send_frames", (PyCFunction)(void (*)(void))send_frames, METH_FASTCALL,
   "send_frames(handle, frames, flags) -> None, or NotImplemented if a frame is not bytes"},
  {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
  PyModuleDef_HEAD_INIT, "_zmqio", "The bridge's multipart send and receive in one call each.", -1, methods,
  NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC
PyInit__zmqio(void)
{ return PyModule_Create(&module);
}
