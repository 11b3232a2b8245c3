/*  common/_dictwalk.h: an exact dict's (key, value) pairs, in PyDict_Next's
    order, read as the array CPython 3.11 keeps them in.

    A dict of str keys only (DICT_KEYS_UNICODE) whose values are in its own
    table (not split) keeps its pairs as an array of entries, in insertion
    order, after the hash index (pycore_dict.h DK_UNICODE_ENTRIES); a
    deleted pair leaves an entry with no key and no value, which
    PyDict_Next skips.  When the table has exactly as many entries as the
    dict has pairs there is no such hole, and entry i is the pair that the
    (i+1)-th PyDict_Next call gives: the learned-layout walks (bridge/
    _schemacheck.c layout_accepts, sim/_csvrow.cc gather_walk) then compare
    the keys and read the values straight from the array, without a call a
    pair (about 30 instructions each, docs/PERFORMANCE.md 21.eng).

    phx_dict_entries(d, n) is that array when d (an exact dict) holds n
    pairs and has that shape, else NULL: any other dict, and every dict on
    other CPython versions (PHX_DICTWALK: the layout is 3.11's), is walked
    with PyDict_Next as before.  Reading the array runs no Python code; the
    caller holds d for as long as it uses the entries' borrowed keys and
    values. */

#ifndef PHX_DICTWALK_H
#define PHX_DICTWALK_H

#include <Python.h>

#if PY_VERSION_HEX >= 0x030B0000 && PY_VERSION_HEX < 0x030C0000
#define PHX_DICTWALK 1
/* CPython 3.11's Include/internal/pycore_dict.h: the keys' header (the
   entries follow the dk_indices bytes) and a str-keyed entry.  The same
   layout as engine/_attrcache.h's phx_dictkeys, spelled here so that C++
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

typedef struct { PyObject *me_key; PyObject *me_value; } phx_dw_entry;

#define PHX_DW_KEYS_UNICODE 1		/* pycore_dict.h DICT_KEYS_UNICODE */
#else
#define PHX_DICTWALK 0
typedef struct { PyObject *me_key; PyObject *me_value; } phx_dw_entry;
#endif

/* d's n pairs as entries, or NULL (walk it with PyDict_Next); d an exact dict */
static inline const phx_dw_entry *
phx_dict_entries(PyObject *d, Py_ssize_t n)
{
#if PHX_DICTWALK
  const PyDictObject *mp = (const PyDictObject *)d;
  const phx_dw_keys *keys = (const phx_dw_keys *)mp->ma_keys;

  if ( mp->ma_values == NULL && mp->ma_used == n && keys->dk_kind == PHX_DW_KEYS_UNICODE &&
       keys->dk_nentries == n )	/* DK_UNICODE_ENTRIES */
    return (const phx_dw_entry *)(keys->dk_indices + ((size_t)1 << keys->dk_log2_index_bytes));
#else
  (void)d;
  (void)n;
#endif
  return NULL;
}

#endif /*PHX_DICTWALK_H*/
