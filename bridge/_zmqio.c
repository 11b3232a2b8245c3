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
    made again after the signal handlers ran (PyErr_CheckSignals: an
    exception a handler raises, KeyboardInterrupt, ends the call), as pyzmq
    does.

    libzmq is the one pyzmq's backend extension uses: init(path, error) is
    given that extension's file (bridge/wire.py), opens it as already loaded
    and looks each function up through it (dlsym on its handle searches the
    extension, then the libraries it needs: pyzmq's bundled libzmq whatever
    its name, or libzmq linked into the extension itself), so another
    libzmq in the process (the system's, loaded by something else) is not
    taken.  init returns (file, (major, minor, patch)): the file the
    functions are in (dladdr) and its zmq_version, for the caller to check
    against pyzmq's; it raises ImportError naming what is missing when they
    cannot be found, and refuses to be bound again to another file.  No
    libzmq headers or link are needed.  zmq_msg_t is declared with libzmq's
    layout: 64 bytes, aligned as a pointer.

    C code sends through the same functions by the capsule C_API
    (bridge/_zmqio_api.h): bridge/_oneway.c, the lockstep ring's one-way
    messages.
*/

#define _GNU_SOURCE			/* dladdr */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <dlfcn.h>
#include <string.h>
#include <errno.h>
#include <stddef.h>

#include "_zmqio_api.h"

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
static void (*p_version)(int *, int *, int *);
static char *bound_file;		/* the file the functions above are in */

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
  void *lib, *f[9];
  static const char *names[9] =
  { "zmq_msg_init", "zmq_msg_close", "zmq_msg_recv", "zmq_msg_data", "zmq_msg_size", "zmq_msg_more",
    "zmq_errno", "zmq_send", "zmq_version" };
  Dl_info info;
  int major = 0, minor = 0, patch = 0;

  (void)self;
  if ( !PyArg_ParseTuple(args, "sO", &path, &factory) )
    return NULL;
  lib = dlopen(path, RTLD_NOW | RTLD_NOLOAD);	/* the one already loaded */
  if ( !lib )
  { PyErr_Format(PyExc_ImportError, "bridge._zmqio: %s is not loaded", path);
    return NULL;
  }
  for(int i = 0; i < 9; i++)		/* all found, or nothing changes */
  { if ( !(f[i] = dlsym(lib, names[i])) )
    { PyErr_Format(PyExc_ImportError, "bridge._zmqio: %s and the libraries it needs export no %s "
		   "(libzmq linked in without its symbols?)", path, names[i]);
      dlclose(lib);
      return NULL;
    }
  }
  if ( !dladdr(f[7], &info) || !info.dli_fname )
  { PyErr_Format(PyExc_ImportError, "bridge._zmqio: the file of %s's zmq_send is unknown", path);
    dlclose(lib);
    return NULL;
  }
  if ( bound_file && strcmp(bound_file, info.dli_fname) != 0 )
  { PyErr_Format(PyExc_ImportError, "bridge._zmqio: bound to %s already, not %s", bound_file, info.dli_fname);
    dlclose(lib);
    return NULL;
  }
  if ( !bound_file && !(bound_file = strdup(info.dli_fname)) )
  { dlclose(lib);
    return PyErr_NoMemory();
  }
  /* lib stays open: its functions are used for ever */
  *(void **)&p_msg_init = f[0];
  *(void **)&p_msg_close = f[1];
  *(void **)&p_msg_recv = f[2];
  *(void **)&p_msg_data = f[3];
  *(void **)&p_msg_size = f[4];
  *(void **)&p_msg_more = f[5];
  *(void **)&p_errno = f[6];
  *(void **)&p_version = f[8];
  *(void **)&p_send = f[7];
  p_version(&major, &minor, &patch);
  Py_INCREF(factory);
  Py_XSETREF(error_factory, factory);
  return Py_BuildValue("s(iii)", bound_file, major, minor, patch);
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

      if ( err == EINTR && PyErr_CheckSignals() == 0 )
	continue;			/* interrupted: again, as pyzmq does */
      if ( err == EINTR )		/* a signal handler raised: that error */
      { p_msg_close(&msg);
	Py_DECREF(out);
	return NULL;
      }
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

static PyObject *send_held(void *sock, PyObject *const *frames, Py_ssize_t n, int flags);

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
  if ( flags == 0 )
  { /* the GIL is released while a frame is sent: another thread may change
       the list (and free its bytes) meanwhile, so the frames are held */
    PyObject *held = PyList_AsTuple(frames), *r;
    if ( !held )
      return NULL;
    r = send_held(sock, &PyTuple_GET_ITEM(held, 0), n, 0);
    Py_DECREF(held);
    return r;
  }
  return send_held(sock, &PyList_GET_ITEM(frames, 0), n, flags);
}

/* frames[0..n-1] (bytes, held by the caller), ZMQ_SNDMORE on all but the last */
static PyObject *
send_held(void *sock, PyObject *const *frames, Py_ssize_t n, int flags)
{ for(Py_ssize_t i = 0; i < n; i++)
  { PyObject *f = frames[i];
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
      if ( err != EINTR )
	return raise_errno(err);
      if ( PyErr_CheckSignals() < 0 )	/* interrupted: the handlers run, and again, as pyzmq does */
	return NULL;
    }
  }
  Py_RETURN_NONE;
}

/* -- the C API (bridge/_zmqio_api.h) ------------------------------------ */

static int
api_bound(void)
{ return p_send != NULL;
}

static int
api_handle(PyObject *underlying, void **handle)
{ return get_handle(underlying, handle) ? 0 : -1;
}

static int
api_send(void *handle, PyObject *const *frames, Py_ssize_t n, int dontwait)
{ PyObject *r = send_held(handle, frames, n, dontwait ? ZMQ_DONTWAIT : 0);

  if ( !r )
    return -1;
  Py_DECREF(r);
  return 0;
}

static const zmqio_api c_api = { api_bound, api_handle, api_send };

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
{ PyObject *m = PyModule_Create(&module), *cap;

  if ( !m )
    return NULL;
  if ( !(cap = PyCapsule_New((void *)&c_api, ZMQIO_API_NAME, NULL)) || PyModule_AddObject(m, "C_API", cap) < 0 )
  { Py_XDECREF(cap);
    Py_DECREF(m);
    return NULL;
  }
  return m;
}
