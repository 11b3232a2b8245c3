/* tactical/_sample_api.h: tactical/_tact.c's trajectory sample for another
   extension (tactical/_fit.c's worst_points), through a capsule.

   _tact.c exports `tactical._tact._sample_api`, a capsule of this struct;
   its sample_core(data, t, q) is the core of `_tact.sample(data, t)` for a
   finite t: 0 with q filled, 1 declined (the Python code samples), -1 with
   an error set. Calling it directly gives the very bits `_tact.sample`
   returns, without a Python call, a float and a 9-tuple a sample.
   sample_core_bounded is the same function, except that it does not
   compute the snap test's distance to the goal where a bound of it
   already says the sample is not within snap (phx_hypot_above, same
   answer); _fit.c uses it only where common/_pymath.h's bound holds (the
   interpreters of tactical.compiled.PYMATH_MATCHES). */

#ifndef PHOENIX_SAMPLE_API_H
#define PHOENIX_SAMPLE_API_H

#define PHX_SAMPLE_API_NAME "tactical._tact._sample_api"

typedef struct
{ int (*sample_core)(PyObject *data, double t, double q[9]);
  int (*sample_core_bounded)(PyObject *data, double t, double q[9]);
} PhxSampleApi;

#endif /* PHOENIX_SAMPLE_API_H */
