/*  bridge/_schemacheck_api.h: bridge._schemacheck's C API, its capsule
    C_ACCEPT: accept_spec(msg, spec) called from C without the call's
    Python objects (engine/_fused.c, when the check it is given is that
    accept_spec).  1 accepted as it is, 0 not, -1 with an error; the same
    answers and errors as the Python call. */

#ifndef PHOENIX_SCHEMACHECK_API_H
#define PHOENIX_SCHEMACHECK_API_H

#define PHX_SCHEMA_API_NAME "bridge._schemacheck.C_ACCEPT"

typedef struct
{ int (*accept_spec)(PyObject *msg, PyObject *spec);
} phx_schema_api;

#endif /*PHOENIX_SCHEMACHECK_API_H*/
