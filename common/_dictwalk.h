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
    with PyDict_Next as before.  Reading the array runs no Python code; the
    caller holds d for as long as it uses the entries' borrowed keys and
    values. */

#ifndef PHX_DICTWALK_H
#define PHX_DICTWALK_H

#include <Python.h>

#if PY_VERSION_HEX >= 0x030B0000 && PY_VERSION_HEX < 0x030C0000 && SIZEOF_VOID_P == SIZEOF_PY_HASH_T
#define PHX_DICTWALK 1
/* CPython 3.11's Include/internal/pycore_dict.h: the keys' header (the
   entries follow the dk_indices bytes).  The same layout as
   engine/_attrcache.h's phx_dictkeys, spelled here so that C++
   (sim/_csvrow.cc) can include it: that header's C is not C++. */
typedef struct
{ Py_ssize_t dk_refcnt;
  uint8_t dk_log2_size;
  uint8_t dk_log2_index_bytes;
  uint8_t dk_kind;
  uint32_t dk_version;
  Py_ssize_t dk_usable;
  Py_ssize_t dk_nentries;
  char dk_indices[1];			/* [] in CPython; only its address is used */
} phx_dw_keys;

#define PHX_DW_KEYS_GENERAL 0		/* pycore_dict.h DICT_KEYS_GENERAL: (hash, key, value) entries */
#define PHX_DW_KEYS_UNICODE 1		/* DICT_KEYS_UNICODE: (key, value) entries, str keys only */
#else
#define PHX_DICTWALK 0
#endif

/* The pairs of d (an exact dict) when it holds n and has one of those
   shapes: the first entry's key, its value just after it, the next entry's
   key *stride pointers on (2: a (key, value) entry; 3: (hash, key, value)).
   NULL: walk d with PyDict_Next. */
static inline PyObject **
phx_dict_pairs(PyObject *d, Py_ssize_t n, int *stride)
{
#if PHX_DICTWALK
  const PyDictObject *mp = (const PyDictObject *)d;
  phx_dw_keys *keys = (phx_dw_keys *)mp->ma_keys;

  if ( mp->ma_values == NULL && mp->ma_used == n && keys->dk_nentries == n &&
       (keys->dk_kind == PHX_DW_KEYS_UNICODE || keys->dk_kind == PHX_DW_KEYS_GENERAL) )
  { PyObject **e = (PyObject **)(keys->dk_indices + ((size_t)1 << keys->dk_log2_index_bytes));
    *stride = keys->dk_kind == PHX_DW_KEYS_UNICODE ? 2 : 3;	/* DK_UNICODE_ENTRIES, DK_ENTRIES */
    return keys->dk_kind == PHX_DW_KEYS_UNICODE ? e : e + 1;	/* past me_hash */
  }
#else
  (void)d;
  (void)n;
#endif
  *stride = 0;
  return NULL;
}

#endif /*PHX_DICTWALK_H*/
