/*  common/_attrcache.h: an instance attribute read and written where the
    interpreter's specialised LOAD_ATTR / STORE_ATTR read and write it.

    CPython 3.11 keeps the attributes of an instance of a Python class
    without __slots__ (Py_TPFLAGS_MANAGED_DICT) as an array of values,
    `PyDictValues`, just before the object, indexed as the class's shared
    keys (`ht_cached_keys`) are; the instance's dict is only made when some
    code asks for it (`__dict__`, vars()).  The bytecode `obj.name` is then
    specialised (LOAD_ATTR_INSTANCE_VALUE, STORE_ATTR_INSTANCE_VALUE, Python
    /ceval.c) to a check of the type's version tag and the array read or
    write at the index found once, where a C extension's PyObject_GetAttr
    makes the whole generic lookup each time (the type's MRO cache, the
    descriptor test, the shared keys' hash lookup: about 190 instructions a
    read, docs/PERFORMANCE.md 20.gap).

    phx_ga(site, obj, name) and phx_sa(site, obj, name, v) are that for one
    call site (a phx_attr_site, zero at first): the first call learns, for
    obj's type, the index of `name` in its shared keys, when

      - the type has a valid version tag (CPython gives a type a new one, or
        0, whenever its dict or a base's changes, so everything learned from
        the type below is known unchanged while the tag is the same: the
        getattr and setattr slots, the MRO's attributes),
      - its instances keep their values inline (Py_TPFLAGS_MANAGED_DICT) and
        its tp_getattro / tp_setattro are the generic ones (no
        __getattribute__, __getattr__, __setattr__),
      - no class in its MRO has a data descriptor of that name (a property,
        a slot: the generic lookup would call it before the instance's
        value), nor a class attribute of that name whose own class is
        mutable (a Python class: it could gain a __set__ later, which
        changes its tag, not tp's; specialize.c refuses these too, MUTABLE),
        and
      - the name is one of the shared keys (the same str object: attribute
        names are interned);

    later calls on an object of a type with that tag read (or replace) the
    value at that index when the object still has its inline values and
    the value is there, exactly what the generic lookup finds then (the
    instance's value comes before a class attribute that is not a data
    descriptor).  An object whose values were turned into a dict (more
    attributes than the shared keys hold, or a vars()) is read from the
    dict's entry at the site's last index when that entry's key is the name
    (LOAD_ATTR_WITH_HINT's way); it is written by the generic code.  Anything else - another type, the values turned into a
    dict, the attribute missing (so that AttributeError, __getattr__ and the
    class attribute come from the generic code), the store of a new
    attribute - is PyObject_GetAttr / PyObject_SetAttr, unchanged.

    Other CPython versions (their layouts differ), or phx_attrcache_on set
    to 0 (each module that includes this header has its own: its
    attr_cache(False), phx_attr_cache_switch, for the tests that compare
    it), call PyObject_GetAttr / PyObject_SetAttr always. */

#ifndef PHX_ATTRCACHE_H
#define PHX_ATTRCACHE_H

#include <Python.h>
#include <structmember.h>	/* PyMemberDef, PyMember_GetOne, PY_AUDIT_READ (phx_member_get) */

#include "_dictlayout.h"

#define PHX_ATTRCACHE PHX_DICTLAYOUT

typedef struct
{ unsigned int tag;			/* the type's version tag learned, or 0 */
  unsigned int no_tag;			/* a type's tag found not cacheable, or 0 */
  Py_ssize_t ix;			/* the value's index in the inline values, or -1 */
  Py_ssize_t hint;			/* the key's last index in the instance's dict, or -1 */
} phx_attr_site;

/* 1: the sites are used; 0: every read and write is the generic one */
static int phx_attrcache_on = 1;

#if PHX_ATTRCACHE
/* pycore_object.h _PyObject_ValuesPointer: the inline values' pointer */
static inline phx_dictvalues *
phx_inline_values(PyObject *obj)
{ return ((phx_dictvalues **)obj)[-4];
}

/* pycore_object.h _PyObject_ManagedDictPointer: the instance's dict, once made */
static inline PyObject *
phx_managed_dict(PyObject *obj)
{ return ((PyObject **)obj)[-3];
}

/* The value of key `name` in an instance's exact dict of str keys, found
   at the site's hint (the entry's index last time; the entries are looked
   through again when the key is not there), as 3.11's LOAD_ATTR_WITH_HINT
   finds it; borrowed, or NULL (no error set) for the generic lookup: a
   dict with other keys than str, the key not in it (the hint is then -1,
   and the site's later reads are the generic ones), a split dict's value
   deleted.  A key is in a dict at most once, so the entry whose key is
   this very str holds its value. */
static inline PyObject *
phx_dict_hinted(phx_attr_site *c, PyObject *dict, PyObject *name)
{ const PyDictObject *mp = (const PyDictObject *)dict;
  const phx_dictkeys *keys = (const phx_dictkeys *)mp->ma_keys;
  Py_ssize_t h = c->hint, n = keys->dk_nentries;

  if ( h < 0 || keys->dk_kind == PHX_DICT_KEYS_GENERAL )
    return NULL;
  const phx_ukey_entry *ent = phx_ukey_entries(keys);
  if ( h >= n || ent[h].me_key != name )
  { for(h = 0; h < n && ent[h].me_key != name; h++)
      ;
    if ( h == n )
    { c->hint = -1;
      return NULL;
    }
    c->hint = h;
  }
  return mp->ma_values != NULL ? ((phx_dictvalues *)mp->ma_values)->values[h] : ent[h].me_value;
}

/* The site learns obj's type (see the file's head); 1 learned, 0 not. */
static int
phx_attr_learn(phx_attr_site *c, PyObject *obj, PyObject *name)
{ PyTypeObject *tp = Py_TYPE(obj);

  if ( !PyUnicode_CheckExact(name) || !PyType_HasFeature(tp, Py_TPFLAGS_MANAGED_DICT) ||
       !PyType_HasFeature(tp, Py_TPFLAGS_HEAPTYPE) ||
       tp->tp_getattro != PyObject_GenericGetAttr || tp->tp_setattro != PyObject_GenericSetAttr )
    goto no;
  PyObject *descr = _PyType_Lookup(tp, name);	/* borrowed; assigns a version tag */
  if ( !PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) || tp->tp_version_tag == 0 )
    return 0;				/* no tag to guard with: not learned, not refused */
  if ( descr != NULL && (Py_TYPE(descr)->tp_descr_set != NULL ||
			 !PyType_HasFeature(Py_TYPE(descr), Py_TPFLAGS_IMMUTABLETYPE)) )
    goto no;				/* a data descriptor: the generic code calls it; or one of
					   a class that can become one (gain __set__) without a
					   new tag for tp (specialize.c's MUTABLE) */
  c->tag = tp->tp_version_tag;
  c->ix = -1;				/* not among the shared keys (yet): the generic code */
  c->hint = 0;
  const phx_dictkeys *keys = (const phx_dictkeys *)((PyHeapTypeObject *)tp)->ht_cached_keys;
  if ( keys != NULL && keys->dk_kind == PHX_DICT_KEYS_SPLIT )
  { const phx_ukey_entry *ent = phx_ukey_entries(keys);
    for(Py_ssize_t i = 0; i < keys->dk_nentries; i++)
      if ( ent[i].me_key == name )
      { c->ix = i;
	break;
      }
  }
  return 1;
no:
  if ( PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) )
    c->no_tag = tp->tp_version_tag;
  return 0;
}

/* obj.name (new reference, or NULL with the error) */
static inline PyObject *
phx_ga(phx_attr_site *c, PyObject *obj, PyObject *name)
{ unsigned int tag = Py_TYPE(obj)->tp_version_tag;

  if ( phx_attrcache_on && tag != 0 && tag != c->no_tag &&
       (tag == c->tag || phx_attr_learn(c, obj, name)) )
  { phx_dictvalues *vals = phx_inline_values(obj);
    PyObject *v, *d;
    if ( vals != NULL )
    { if ( c->ix >= 0 && (v = vals->values[c->ix]) != NULL )
	return Py_NewRef(v);
    } else if ( (d = phx_managed_dict(obj)) != NULL && PyDict_CheckExact(d) &&
		(v = phx_dict_hinted(c, d, name)) != NULL )
      return Py_NewRef(v);
  }
  return PyObject_GetAttr(obj, name);
}

/* obj.name = v (0, or -1 with the error) */
static inline int
phx_sa(phx_attr_site *c, PyObject *obj, PyObject *name, PyObject *v)
{ unsigned int tag = Py_TYPE(obj)->tp_version_tag;

  if ( phx_attrcache_on && tag != 0 && tag != c->no_tag &&
       (tag == c->tag || phx_attr_learn(c, obj, name)) )
  { phx_dictvalues *vals = phx_inline_values(obj);
    PyObject *old;
    if ( vals != NULL && c->ix >= 0 && (old = vals->values[c->ix]) != NULL )
    { vals->values[c->ix] = Py_NewRef(v);	/* STORE_ATTR_INSTANCE_VALUE's replace */
      Py_DECREF(old);
      return 0;
    }
  }
  return PyObject_SetAttr(obj, name, v);
}
#else
static inline PyObject *
phx_ga(phx_attr_site *c, PyObject *obj, PyObject *name)
{ (void)c;
  return PyObject_GetAttr(obj, name);
}

static inline int
phx_sa(phx_attr_site *c, PyObject *obj, PyObject *name, PyObject *v)
{ (void)c;
  return PyObject_SetAttr(obj, name, v);
}
#endif

/* truth of obj.name (as Python's `if obj.name`), through a site */
static inline int
phx_ga_true(phx_attr_site *c, PyObject *obj, PyObject *name)
{ PyObject *v = phx_ga(c, obj, name);
  if ( v == NULL )
    return -1;
  int b = PyObject_IsTrue(v);
  Py_DECREF(v);
  return b;
}

/* obj.name is want (1, 0; -1 with the error), through a site */
static inline int
phx_ga_is(phx_attr_site *c, PyObject *obj, PyObject *name, PyObject *want)
{ PyObject *v = phx_ga(c, obj, name);
  if ( v == NULL )
    return -1;
  int is = v == want;
  Py_DECREF(v);
  return is;
}

/* a module's attr_cache(on=None): whether its sites are used; sets it when
   on is given (not None); returns the setting before (a bool) */
static inline PyObject *
phx_attr_cache_switch(PyObject *const *args, Py_ssize_t nargs)
{ int was = PHX_ATTRCACHE && phx_attrcache_on;
  if ( nargs > 1 )
  { PyErr_Format(PyExc_TypeError, "attr_cache(on=None) takes at most 1 argument, got %zd", nargs);
    return NULL;
  }
  if ( nargs == 1 && args[0] != Py_None )
  { int on = PyObject_IsTrue(args[0]);
    if ( on < 0 )
      return NULL;
    phx_attrcache_on = on;
  }
  return PyBool_FromLong(was);
}

/* a C type's member read at once (phx_member_get): the type (borrowed: its
   tag, which a freed type's successor cannot have, is checked too), its
   version tag then, the name learned (a strong reference), the member */
typedef struct
{ PyTypeObject *tp;
  unsigned int tag;
  PyObject *name;
  PyMemberDef *def;
} phx_member_site;

/* obj.name for an attribute that obj's type (a C type: sim/_world.c's Core)
   declares as a member (PyMemberDef, e.g. T_DOUBLE), read as
   PyObject_GenericGetAttr reads it then: a member descriptor is a data
   descriptor, so what the type's MRO gives for the name is called before
   any instance attribute, and its __get__ is PyMember_GetOne on the
   object.  The site learns, for obj's type, that member, when the type has
   the generic getattro and a valid version tag and the name's attribute in
   its MRO is a member descriptor of that type or a base without an audit
   on reads; later objects of that type, with the same tag (any change of
   the type's or a base's dict gives it a new one), are read with
   PyMember_GetOne at once.  Anything else is PyObject_GetAttr. */
static inline PyObject *
phx_member_get(phx_member_site *site, PyObject *obj, PyObject *name)
{ PyTypeObject *tp = Py_TYPE(obj);
  if ( !phx_attrcache_on )
    return PyObject_GetAttr(obj, name);
  if ( site->tp == tp && site->name == name && site->tag != 0 && tp->tp_version_tag == site->tag &&
       PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) )
    return PyMember_GetOne((const char *)obj, site->def);
  site->tp = NULL;
  Py_CLEAR(site->name);
  if ( tp->tp_getattro == PyObject_GenericGetAttr )
  { PyObject *descr = _PyType_Lookup(tp, name);	/* borrowed; assigns a version tag */
    if ( descr != NULL && Py_IS_TYPE(descr, &PyMemberDescr_Type) &&
	 PyType_IsSubtype(tp, PyDescr_TYPE(descr)) &&
	 !(((PyMemberDescrObject *)descr)->d_member->flags & PY_AUDIT_READ) &&
	 PyType_HasFeature(tp, Py_TPFLAGS_VALID_VERSION_TAG) && tp->tp_version_tag != 0 )
    { site->tp = tp;
      site->tag = tp->tp_version_tag;
      site->name = Py_NewRef(name);
      site->def = ((PyMemberDescrObject *)descr)->d_member;
    }
  }
  return PyObject_GetAttr(obj, name);
}

#endif /* PHX_ATTRCACHE_H */
