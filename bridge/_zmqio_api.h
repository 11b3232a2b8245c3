/*  bridge/_zmqio_api.h: what bridge/_zmqio.c gives C code (bridge/_oneway.c)
    through the capsule `bridge._zmqio.C_API`.

    One home for the bridge's multipart send: the same libzmq calls, the
    same errors (the exception bridge/wire.py's error factory makes for a
    libzmq errno) and the same handling of EINTR as _zmqio.send_frames. */

#ifndef PHOENIX_ZMQIO_API_H
#define PHOENIX_ZMQIO_API_H

#include <Python.h>

#define ZMQIO_API_NAME "bridge._zmqio.C_API"

typedef struct
{ /* 1 when init() has bound libzmq (bridge.wire.COMPILED), else 0 */
  int (*bound)(void);
  /* the libzmq handle of pyzmq's Socket.underlying (an int; 0, a closed
     socket, raises ENOTSOCK's exception as _zmqio.send_frames does): 0 and
     *handle set, or -1 with the exception set */
  int (*handle)(PyObject *underlying, void **handle);
  /* send frames[0..n-1] (exact bytes, held by the caller), ZMQ_SNDMORE on
     all but the last, `dontwait` (0 or 1) on each; 0, or -1 with the
     exception set (zmq.Again when the peer's queue is full and dontwait) */
  int (*send)(void *handle, PyObject *const *frames, Py_ssize_t n, int dontwait);
} zmqio_api;

#endif
