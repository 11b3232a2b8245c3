/*  common/_dictwalk.h: an exact dict's (key, value) pairs, in PyDict_Next's
    order, read as the array CPython 3.11 keeps them in.

    A dict whose values are in its own table (not split) keeps its pairs as
    an array of entries, in insertion order, after the hash index
    (pycore_dict.h DK_ENTRIES: hash, key, value; DK_UNICODE_ENTRIES: key,
    value, for a table of str keys only); a deleted pair leaves an entry
    with no key and no value, which PyDict_Next skips.  When the table has exactly as many entries as the
    dict has pairs there is no such hole, and entry i is the pair that the
    (i+1)-th PyDict_Next call gives: the learned-layout walks (bridge/
    _schemacheck.c layout_accepts, sim/_csvrow.cc gather_walk) then compare
    the keys and read the values straight from the array, without a call a
    pair (about 30 instructions each, docs/PERFORMANCE.md 21.eng), and
    engine/_fused.c's dict_from puts a new dict's values in place.

    phx_dict_pairs(d, n, &stride) is that array when d (an exact dict) holds
    n pairs and has that shape, else NULL: any other dict, and every dict on
    other CPython versions (PHX_DICTWALK: the layout is 3.11's), is walked
    with PyDict_Next as before.  phx_dict_get_hinted(d, k, &hint) reads
    d[k] at the entry where k was found last time (LOAD_ATTR_WITH_HINT's way
    with an instance's dict), else looks it up.  Reading the array runs no
    Python code; the caller holds d for as long as it uses the entries'
    borrowed keys and values. */

#ifndef PHX_DICTWALK_H
#define PHX_DICTWALK_H

#include <Python.h>

#include "_dictkeys.h"	/* phx_dictkeys, the kinds of table */

#if PHX_DICTKEYS && SIZEOF_VOID_P == SIZEOF_PY_HASH_T
#define PHX_DICTWALK 1
#else
#define PHX_DICTWALK 0
#endif

/* d's entries (d an exact dict), holes included: the first one's key, its
   value just after it, the next entry's key *stride pointers on (2: a
   (key, value) entry; 3: (hash, key, value)), *n of them (a hole: no key,
   no value).  NULL: d is split, or the layout is not known here. */
static inline PyObject **
phx_dict_table(PyObject *d, Py_ssize_t *n, int *stride)
{
#if PHX_DICTWALK
  const PyDictObject *mp = (const PyDictObject *)d;
  phx_dictkeys *keys = (phx_dictkeys *)mp->ma_keys;

  if ( mp->ma_values == NULL && (keys->dk_kind == PHX_DICT_KEYS_UNICODE || keys->dk_kind == PHX_DICT_KEYS_GENERAL) )
  { PyObject **e = (PyObject **)(keys->dk_indices + ((size_t)1 << keys->dk_log2_index_bytes));
    *n = keys->dk_nentries;
    *stride = keys->dk_kind == PHX_DICT_KEYS_UNICODE ? 2 : 3;	/* DK_UNICODE_ENTRIES, DK_ENTRIES */
    return keys->dk_kind == PHX_DICT_KEYS_UNICODE ? e : e + 1;	/* past me_hash */
  }
#else
  (void)d;
#endif
  *n = 0;
  *stride = 0;
  return NULL;
}

/* The pairs of d (an exact dict) when it holds n and its table has no
   hole: PyDict_Next's i-th pair is entry i.  NULL: walk d with PyDict_Next. */
static inline PyObject **
phx_dict_pairs(PyObject *d, Py_ssize_t n, int *stride)
{ Py_ssize_t ne;
  PyObject **e = phx_dict_table(d, &ne, stride);
  return e != NULL && ne == n && PyDict_GET_SIZE(d) == n ? e : NULL;
}

/* d[k] (borrowed), d an exact dict and k an exact str, read from the entry
   of index *hint when that entry's key is k itself and it has a value (a
   dict holds a key once, so that entry is k's), in a table of exact str
   keys only (stride 2): its look-up of k compares str with str alone and
   runs no Python code, so skipping it skips nothing but the work.  Else
   PyDict_GetItemWithError's answer (a table with other keys: one of them
   could have k's hash and an __eq__ that the look-up calls), and, when the
   table is then one of str keys only (the only kind read at a hint), *hint
   is learned: the index of k's entry (the table read again, as the look-up
   may have run such an __eq__), or -1.  NULL: not there, or an error set
   (PyDict_GetItemWithError's). */
static inline PyObject *
phx_dict_get_hinted(PyObject *d, PyObject *k, Py_ssize_t *hint)
{ Py_ssize_t n, h = *hint;
  int stride;
  PyObject **e = phx_dict_table(d, &n, &stride);

  if ( e != NULL && stride == 2 && h >= 0 && h < n && e[h*stride] == k && e[h*stride+1] != NULL &&
       PyUnicode_CheckExact(k) )
    return e[h*stride+1];
  PyObject *v = PyDict_GetItemWithError(d, k);
  if ( v != NULL && (e = phx_dict_table(d, &n, &stride)) != NULL && stride == 2 )
  { for(h = 0; h < n && e[h*stride] != k; h++)
      ;
    *hint = h < n ? h : -1;
  }
  return v;
}

#endif /*PHX_DICTWALK_H*/
