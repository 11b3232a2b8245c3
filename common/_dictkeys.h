/*  common/_dictkeys.h: CPython 3.11's dict-keys header, in C and C++.

    The one copy of the layout of Include/internal/pycore_dict.h's
    PyDictKeysObject (3.11): the header, whose entries follow the
    dk_indices bytes (DK_ENTRIES: (hash, key, value) for a table of any
    keys; DK_UNICODE_ENTRIES: (key, value) for a table of str keys only),
    and the kinds of table.  common/_dictlayout.h (C) and
    common/_dictwalk.h (C and C++: sim/_csvrow.cc) read dicts through it,
    each under its own check of the version.  PHX_DICTKEYS is 1 on 3.11
    only; nothing may read a dict's insides where it is 0. */

#ifndef PHX_DICTKEYS_H
#define PHX_DICTKEYS_H

#include <Python.h>
#include <stdint.h>

#if PY_VERSION_HEX >= 0x030B0000 && PY_VERSION_HEX < 0x030C0000
#define PHX_DICTKEYS 1

typedef struct
{ Py_ssize_t dk_refcnt;
  uint8_t dk_log2_size;
  uint8_t dk_log2_index_bytes;
  uint8_t dk_kind;
  uint32_t dk_version;
  Py_ssize_t dk_usable;
  Py_ssize_t dk_nentries;
  char dk_indices[];			/* only its address is used (the entries follow) */
} phx_dictkeys;

#define PHX_DICT_KEYS_GENERAL 0	/* pycore_dict.h DICT_KEYS_GENERAL (any keys: (hash, key, value) entries) */
#define PHX_DICT_KEYS_UNICODE 1	/* DICT_KEYS_UNICODE (str keys, no hashes stored: (key, value) entries) */
#define PHX_DICT_KEYS_SPLIT 2		/* DICT_KEYS_SPLIT (a type's shared keys, the values apart) */
#else
#define PHX_DICTKEYS 0
#endif

#endif /* PHX_DICTKEYS_H */
