// CSV lines of the world's logs in one call (sim/csvrow.py: csv_line, csv_lines).
//
// The text is the one bridge.runlog.fmt gives, cell by cell:
//   - bool: "1" or "0";
//   - float (exact type): Python's repr, i.e. the shortest digits that read
//     back as the same double, laid out as float_repr does: fixed point when
//     the decimal exponent is in [-4, 16), with ".0" when there is no
//     fraction, else d.ddde[+-]XX with at least two exponent digits; "inf",
//     "-inf", "nan"; "0.0" and "-0.0";
//   - a float subclass: repr(value) (its own __repr__);
//   - anything else: str(value) (a str as it is), in double quotes with inner
//     quotes doubled when it holds a comma, a quote, CR or LF (RFC 4180).
// The shortest digits come from std::to_chars (C++17; GCC's is Ryu-based),
// Python's from David Gay's dtoa in mode 0: both give the shortest digit
// string that reads back as the double and, among those, the one nearest to
// it, so the same digits (tests/test_csvrow.py compares them with repr on
// millions of doubles). The world service calls this for every telemetry
// and sonar row (docs/PERFORMANCE.md section 12).

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <string>

namespace {

// Write repr(x) of a finite or non-finite double at w (room for 32 chars);
// returns the end.
char *write_float(char *w, double x) {
    if (std::isnan(x)) {
        std::memcpy(w, "nan", 3);
        return w + 3;
    }
    if (std::isinf(x)) {
        if (x < 0) *w++ = '-';
        std::memcpy(w, "inf", 3);
        return w + 3;
    }
    if (x == 0.0) {
        if (std::signbit(x)) *w++ = '-';
        std::memcpy(w, "0.0", 3);
        return w + 3;
    }
    char buf[40];
    std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::scientific);
    // buf: [-]d[.ddd]e[+-]XX[X]
    const char *p = buf, *end = r.ptr;
    if (*p == '-') {
        *w++ = '-';
        ++p;
    }
    char digits[24];
    int nd = 0;
    digits[nd++] = *p++;                 // the leading digit
    if (*p == '.')
        for (++p; *p != 'e'; ++p) digits[nd++] = *p;
    ++p;                                 // 'e'
    bool eneg = *p++ == '-';
    int exp10 = 0;
    while (p < end) exp10 = exp10 * 10 + (*p++ - '0');
    if (eneg) exp10 = -exp10;
    int decpt = exp10 + 1;               // digits d1 d2 ... with the point after decpt of them
    if (decpt > -4 && decpt <= 16) {
        if (decpt <= 0) {                // 0.000ddd
            *w++ = '0';
            *w++ = '.';
            for (int i = 0; i < -decpt; ++i) *w++ = '0';
            std::memcpy(w, digits, nd);
            return w + nd;
        }
        if (decpt >= nd) {               // ddd000.0
            std::memcpy(w, digits, nd);
            w += nd;
            for (int i = 0; i < decpt - nd; ++i) *w++ = '0';
            *w++ = '.';
            *w++ = '0';
            return w;
        }
        std::memcpy(w, digits, decpt);   // dd.ddd
        w += decpt;
        *w++ = '.';
        std::memcpy(w, digits + decpt, nd - decpt);
        return w + (nd - decpt);
    }
    *w++ = digits[0];                    // d.ddde[+-]XX
    if (nd > 1) {
        *w++ = '.';
        std::memcpy(w, digits + 1, nd - 1);
        w += nd - 1;
    }
    int e = decpt - 1;
    *w++ = 'e';
    *w++ = e < 0 ? '-' : '+';
    if (e < 0) e = -e;
    // at least two exponent digits ("%02d"), at most three for a double
    if (e >= 100) *w++ = char('0' + e / 100);
    *w++ = char('0' + e / 10 % 10);
    *w++ = char('0' + e % 10);
    return w;
}

// Append repr(x) of a finite or non-finite double.
void append_float(std::string &out, double x) {
    char buf[32];
    out.append(buf, write_float(buf, x) - buf);
}

// Append the text of a str object, quoted if it must be; false on error.
bool append_text(std::string &out, PyObject *s) {
    Py_ssize_t n;
    const char *u = PyUnicode_AsUTF8AndSize(s, &n);
    if (u == nullptr) return false;
    bool quote = false;
    for (Py_ssize_t i = 0; i < n; ++i) {
        char c = u[i];
        if (c == ',' || c == '"' || c == '\n' || c == '\r') {
            quote = true;
            break;
        }
    }
    if (!quote) {
        out.append(u, n);
        return true;
    }
    out += '"';
    for (Py_ssize_t i = 0; i < n; ++i) {
        if (u[i] == '"') out += '"';
        out += u[i];
    }
    out += '"';
    return true;
}

// Append one cell; false on error (a Python exception is set).
bool append_cell(std::string &out, PyObject *v) {
    if (PyFloat_CheckExact(v)) {
        append_float(out, PyFloat_AS_DOUBLE(v));
        return true;
    }
    if (PyBool_Check(v)) {
        out += v == Py_True ? '1' : '0';
        return true;
    }
    if (PyUnicode_CheckExact(v)) return append_text(out, v);
    if (PyLong_CheckExact(v)) {   // an int (not a bool, handled above): str(int)
        int overflow = 0;
        long long x = PyLong_AsLongLongAndOverflow(v, &overflow);
        if (!overflow) {
            if (x == -1 && PyErr_Occurred()) return false;
            char buf[24];
            std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, x);
            out.append(buf, r.ptr - buf);
            return true;
        }   // beyond 64 bits: str() below
    }
    if (PyFloat_Check(v)) {    // a subclass: its repr, unquoted (as fmt)
        PyObject *r = PyObject_Repr(v);
        if (r == nullptr) return false;
        Py_ssize_t n;
        const char *u = PyUnicode_AsUTF8AndSize(r, &n);
        if (u != nullptr) out.append(u, n);
        Py_DECREF(r);
        return u != nullptr;
    }
    PyObject *s = PyObject_Str(v);
    if (s == nullptr) return false;
    bool ok = append_text(out, s);
    Py_DECREF(s);
    return ok;
}

bool append_line(std::string &out, PyObject *row) {
    PyObject *seq = PySequence_Fast(row, "a row must be a sequence");
    if (seq == nullptr) return false;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    bool ok = true;
    for (Py_ssize_t i = 0; i < n && ok; ++i) {
        if (i) out += ',';
        ok = append_cell(out, items[i]);
    }
    Py_DECREF(seq);
    out += '\n';
    return ok;
}

PyObject *to_str(const std::string &out) {
    // the usual line is ASCII: copied into a str of one byte per character
    // (the same str object as the decoder would give, without decoding)
    const unsigned char *p = reinterpret_cast<const unsigned char *>(out.data());
    size_t n = out.size();
    for (size_t i = 0; i < n; ++i)
        if (p[i] >= 0x80) return PyUnicode_DecodeUTF8(out.data(), (Py_ssize_t)n, "strict");
    PyObject *s = PyUnicode_New((Py_ssize_t)n, 127);
    if (s == nullptr) return nullptr;
    std::memcpy(PyUnicode_DATA(s), out.data(), n);
    return s;
}

// Append the cells m[k] for the keys k of `keys` (a tuple), each after a
// comma; false on error (a KeyError names a missing key, as m[k] would).
bool append_mapped(std::string &out, PyObject *m, PyObject *keys) {
    if (!PyTuple_Check(keys)) {
        PyErr_SetString(PyExc_TypeError, "the keys must be a tuple");
        return false;
    }
    Py_ssize_t n = PyTuple_GET_SIZE(keys);
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *k = PyTuple_GET_ITEM(keys, i);
        PyObject *v;
        if (PyDict_CheckExact(m)) {
            v = PyDict_GetItemWithError(m, k);     // borrowed
            if (v == nullptr) {
                if (!PyErr_Occurred()) PyErr_SetObject(PyExc_KeyError, k);
                return false;
            }
            Py_INCREF(v);
        } else {
            v = PyObject_GetItem(m, k);
            if (v == nullptr) return false;
        }
        out += ',';
        bool ok = append_cell(out, v);
        Py_DECREF(v);
        if (!ok) return false;
    }
    return true;
}

// csv_line_mapped(head, parts): the line of (*head, *(m[k] for m, keys in parts for k in keys)).
PyObject *csv_line_mapped(PyObject *, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "csv_line_mapped(head, parts) takes 2 arguments, got %zd", nargs);
        return nullptr;
    }
    PyObject *head = PySequence_Fast(args[0], "head must be a sequence of cells");
    if (head == nullptr) return nullptr;
    PyObject *parts = PySequence_Fast(args[1], "parts must be a sequence of (mapping, keys) pairs");
    if (parts == nullptr) {
        Py_DECREF(head);
        return nullptr;
    }
    std::string out;
    out.reserve(640);
    bool ok = true;
    Py_ssize_t nh = PySequence_Fast_GET_SIZE(head);
    PyObject **hs = PySequence_Fast_ITEMS(head);
    for (Py_ssize_t i = 0; i < nh && ok; ++i) {
        if (i) out += ',';
        ok = append_cell(out, hs[i]);
    }
    Py_ssize_t np = PySequence_Fast_GET_SIZE(parts);
    PyObject **ps = PySequence_Fast_ITEMS(parts);
    for (Py_ssize_t i = 0; i < np && ok; ++i) {
        if (!PyTuple_Check(ps[i]) || PyTuple_GET_SIZE(ps[i]) != 2) {
            PyErr_SetString(PyExc_TypeError, "parts must be a sequence of (mapping, keys) pairs");
            ok = false;
            break;
        }
        ok = append_mapped(out, PyTuple_GET_ITEM(ps[i], 0), PyTuple_GET_ITEM(ps[i], 1));
    }
    Py_DECREF(head);
    Py_DECREF(parts);
    if (!ok) return nullptr;
    if (nh == 0 && out.size() && out[0] == ',') out.erase(0, 1);   // no head: no leading comma
    out += '\n';
    return to_str(out);
}

PyObject *csv_line(PyObject *, PyObject *row) {
    std::string out;
    out.reserve(640);
    if (!append_line(out, row)) return nullptr;
    return to_str(out);
}

PyObject *csv_lines(PyObject *, PyObject *rows) {
    PyObject *seq = PySequence_Fast(rows, "rows must be a sequence");
    if (seq == nullptr) return nullptr;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    std::string out;
    out.reserve(80 * (size_t)(n > 0 ? n : 1));
    bool ok = true;
    for (Py_ssize_t i = 0; i < n && ok; ++i) ok = append_line(out, items[i]);
    Py_DECREF(seq);
    if (!ok) return nullptr;
    return to_str(out);
}

PyObject *float_repr(PyObject *, PyObject *v) {
    double x = PyFloat_AsDouble(v);
    if (x == -1.0 && PyErr_Occurred()) return nullptr;
    std::string out;
    append_float(out, x);
    return to_str(out);
}

PyMethodDef methods[] = {
    {"csv_line", csv_line, METH_O, "csv_line(row) -> one CSV line (newline included) of a sequence of cells"},
    {"csv_lines", csv_lines, METH_O, "csv_lines(rows) -> the CSV lines of a sequence of rows, joined"},
    {"csv_line_mapped", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(csv_line_mapped)),
     METH_FASTCALL,
     "csv_line_mapped(head, parts) -> the line of (*head, *(m[k] for m, keys in parts for k in keys))"},
    {"float_repr", float_repr, METH_O, "float_repr(x) -> repr(float(x)), for the tests"},
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csvrow", "CSV lines of log rows (sim/_csvrow.cc).",
                      -1, methods, nullptr, nullptr, nullptr, nullptr};

}  // namespace

PyMODINIT_FUNC PyInit__csvrow(void) { return PyModule_Create(&module); }
