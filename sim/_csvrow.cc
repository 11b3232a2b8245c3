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
// The shortest digits come from sim/_shortest.h (Ryu's algorithm, written
// out with its tables, sim/_ryu_tables.h), Python's from David Gay's dtoa in
// mode 0: both give the shortest digit string that reads back as the double
// and, among those, the one nearest to it, so the same digits
// (tests/test_csvrow.py compares them with repr on millions of doubles, and
// with std::to_chars', which these lines used before: float_repr_tochars). The world service calls this for every telemetry
// and sonar row (docs/PERFORMANCE.md section 12).

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string>

#include "_csvrow_api.h"
#include "_shortest.h"

namespace {

// Write repr(x) of a finite or non-finite double at w (room for 32 chars);
// returns the end.
char *write_float(char *w, double x) { return phx_write_repr(w, x); }

// write_float as it was written before sim/_shortest.h, on std::to_chars'
// digits (a second method for the tests: float_repr_tochars).
char *write_float_tochars(char *w, double x) {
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
    // buf: [-]d[.ddd]e[+-]XX[X], the exponent two or three digits (a double's
    // is at most 324); read in place, no copy of the digits
    const char *p = buf, *end = r.ptr;
    if (*p == '-') {
        *w++ = '-';
        ++p;
    }
    const char *ep = end[-4] == 'e' ? end - 4 : end - 5;    // the 'e'
    int exp10 = 0;
    for (const char *q = ep + 2; q < end; ++q) exp10 = exp10 * 10 + (*q - '0');
    if (ep[1] == '-') exp10 = -exp10;
    int decpt = exp10 + 1;               // digits d1 d2 ... with the point after decpt of them
    if (!(decpt > -4 && decpt <= 16)) {  // d.ddde[+-]XX: to_chars' own layout ("%02d" exponent)
        std::memcpy(w, p, end - p);
        return w + (end - p);
    }
    const char d0 = p[0];                // the leading digit, then the rest frac[0..nf)
    const char *frac = p + 2;
    const int nf = p[1] == '.' ? int(ep - frac) : 0;
    const int nd = 1 + nf;
    if (decpt <= 0) {                    // 0.000ddd
        *w++ = '0';
        *w++ = '.';
        for (int i = 0; i < -decpt; ++i) *w++ = '0';
        *w++ = d0;
        std::memcpy(w, frac, nf);
        return w + nf;
    }
    *w++ = d0;
    if (decpt >= nd) {                   // ddd000.0
        std::memcpy(w, frac, nf);
        w += nf;
        for (int i = 0; i < decpt - nd; ++i) *w++ = '0';
        *w++ = '.';
        *w++ = '0';
        return w;
    }
    std::memcpy(w, frac, decpt - 1);     // dd.ddd
    w += decpt - 1;
    *w++ = '.';
    std::memcpy(w, frac + decpt - 1, nf - (decpt - 1));
    return w + (nf - (decpt - 1));
}

// The text of a line or of a tick's lines, built in place: what these
// functions used of std::string (append, +=, data, size, reserve, erase of
// the first char), on a buffer of 1 KiB on the stack that moves to the heap
// when a text outgrows it, and `tail` / `commit` to write a cell's
// characters where they go (no copy through a second buffer). A failed
// allocation is remembered; `failed()` then makes the caller raise
// MemoryError (std::string would have thrown).
class Text {
  public:
    Text() : b_(local_), n_(0), cap_(sizeof local_), failed_(false) {}
    ~Text() {
        if (b_ != local_) std::free(b_);
    }
    Text(const Text &) = delete;
    Text &operator=(const Text &) = delete;

    const char *data() const { return b_; }
    size_t size() const { return n_; }
    bool failed() const { return failed_; }
    char operator[](size_t i) const { return b_[i]; }
    void reserve(size_t k) { room(k > n_ ? k - n_ : 0); }
    void append(const char *s, size_t k) {
        if (!room(k)) return;
        std::memcpy(b_ + n_, s, k);
        n_ += k;
    }
    Text &operator+=(char c) {
        if (room(1)) b_[n_++] = c;
        return *this;
    }
    void erase_first() {            // erase(0, 1)
        if (n_ == 0) return;
        std::memmove(b_, b_ + 1, --n_);
    }
    // room for k more chars at the end: where to write them, or nullptr
    char *tail(size_t k) { return room(k) ? b_ + n_ : nullptr; }
    void commit(const char *end) { n_ = size_t(end - b_); }

  private:
    bool room(size_t k) {
        if (n_ + k <= cap_) return !failed_;
        if (failed_) return false;
        size_t cap = cap_ * 2 > n_ + k ? cap_ * 2 : n_ + k;
        char *b = static_cast<char *>(b_ == local_ ? std::malloc(cap) : std::realloc(b_, cap));
        if (b == nullptr) {
            failed_ = true;
            return false;
        }
        if (b_ == local_) std::memcpy(b, local_, n_);
        b_ = b;
        cap_ = cap;
        return true;
    }
    char local_[1024];
    char *b_;
    size_t n_, cap_;
    bool failed_;
};

// Append repr(x) of a finite or non-finite double (at most 24 chars).
void append_float(Text &out, double x) {
    char *w = out.tail(32);
    if (w != nullptr) out.commit(write_float(w, x));
}

// Append the text of a str object, quoted if it must be; false on error.
bool append_text(Text &out, PyObject *s) {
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
bool append_cell(Text &out, PyObject *v) {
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

bool append_line(Text &out, PyObject *row) {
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

PyObject *to_str(const Text &out) {
    if (out.failed()) return PyErr_NoMemory();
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
bool append_mapped(Text &out, PyObject *m, PyObject *keys) {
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

// The head's cells into out, comma-separated (the start of a mapped line).
bool append_head(Text &out, PyObject *const *hs, Py_ssize_t nh) {
    bool ok = true;
    for (Py_ssize_t i = 0; i < nh && ok; ++i) {
        if (i) out += ',';
        ok = append_cell(out, hs[i]);
    }
    return ok;
}

// The end of a mapped line: no leading comma when there was no head, the newline.
void end_mapped(Text &out, Py_ssize_t nh) {
    if (nh == 0 && out.size() && out[0] == ',') out.erase_first();
    out += '\n';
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
    Text out;
    Py_ssize_t nh = PySequence_Fast_GET_SIZE(head);
    bool ok = append_head(out, PySequence_Fast_ITEMS(head), nh);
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
    end_mapped(out, nh);
    return to_str(out);
}

PyObject *csv_line(PyObject *, PyObject *row) {
    Text out;
    if (!append_line(out, row)) return nullptr;
    return to_str(out);
}

// The text of csv_lines(rows) into out; false with the Python error set.
static bool lines_text(PyObject *rows, Text &out) {
    PyObject *seq = PySequence_Fast(rows, "rows must be a sequence");
    if (seq == nullptr) return false;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    out.reserve(80 * (size_t)(n > 0 ? n : 1));
    bool ok = true;
    for (Py_ssize_t i = 0; i < n && ok; ++i) ok = append_line(out, items[i]);
    Py_DECREF(seq);
    return ok;
}

PyObject *csv_lines(PyObject *, PyObject *rows) {
    Text out;
    if (!lines_text(rows, out)) return nullptr;
    return to_str(out);
}

PyObject *float_repr(PyObject *, PyObject *v) {
    double x = PyFloat_AsDouble(v);
    if (x == -1.0 && PyErr_Occurred()) return nullptr;
    Text out;
    append_float(out, x);
    return to_str(out);
}

PyObject *float_repr_tochars(PyObject *, PyObject *v) {
    double x = PyFloat_AsDouble(v);
    if (x == -1.0 && PyErr_Occurred()) return nullptr;
    char buf[32];
    Text out;
    out.append(buf, size_t(write_float_tochars(buf, x) - buf));
    return to_str(out);
}

// floats_differ(xs): the indices of the doubles of the buffer xs (native
// doubles, e.g. array('d')) whose write_float text is not repr's, for the
// tests (millions of doubles without a Python call each); repr is Python's
// own (float.__repr__), called only for the ones whose text is not the
// to_chars one's, so a difference from either is found.
PyObject *floats_differ(PyObject *, PyObject *buf) {
    Py_buffer view;
    if (PyObject_GetBuffer(buf, &view, PyBUF_CONTIG_RO) < 0) return nullptr;
    PyObject *out = PyList_New(0);
    const double *xs = static_cast<const double *>(view.buf);
    Py_ssize_t n = view.len / (Py_ssize_t)sizeof(double);
    for (Py_ssize_t i = 0; out != nullptr && i < n; ++i) {
        char a[32], b[32];
        size_t na = size_t(write_float(a, xs[i]) - a), nb = size_t(write_float_tochars(b, xs[i]) - b);
        if (na == nb && std::memcmp(a, b, na) == 0) continue;
        PyObject *ix = PyLong_FromSsize_t(i);
        if (ix == nullptr || PyList_Append(out, ix) < 0) Py_CLEAR(out);
        Py_XDECREF(ix);
    }
    PyBuffer_Release(&view);
    return out;
}

// -- the C API (sim/_csvrow_api.h): the same text as bytes ---------------

PyObject *to_bytes(const Text &out) {
    if (out.failed()) return PyErr_NoMemory();
    return PyBytes_FromStringAndSize(out.data(), (Py_ssize_t)out.size());
}

// csv_line_mapped's line of head[0..nh-1] and the (mapping, keys) pairs laid
// out flat, as bytes; formatted by the same functions in the same order.
PyObject *mapped_bytes(PyObject *const *head, Py_ssize_t nh, PyObject *const *pairs, Py_ssize_t np) {
    Text out;
    bool ok = append_head(out, head, nh);
    for (Py_ssize_t i = 0; i < np && ok; ++i) ok = append_mapped(out, pairs[2 * i], pairs[2 * i + 1]);
    if (!ok) return nullptr;
    end_mapped(out, nh);
    return to_bytes(out);
}

// csv_lines(rows) as bytes.
PyObject *lines_bytes(PyObject *rows) {
    Text out;
    if (!lines_text(rows, out)) return nullptr;
    return to_bytes(out);
}

const csvrow_api C_API = {mapped_bytes, lines_bytes};

// For the tests: the C API's two functions called from Python (csv_line_mapped's
// and csv_lines' arguments), so that their bytes can be compared with the text's.
PyObject *py_mapped_bytes(PyObject *, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2) {
        PyErr_Format(PyExc_TypeError, "mapped_bytes(head, parts) takes 2 arguments, got %zd", nargs);
        return nullptr;
    }
    PyObject *head = PySequence_Tuple(args[0]);
    if (head == nullptr) return nullptr;
    PyObject *parts = PySequence_Tuple(args[1]);
    PyObject *flat = parts == nullptr ? nullptr : PyTuple_New(2 * PyTuple_GET_SIZE(parts));
    PyObject *res = nullptr;
    bool ok = flat != nullptr;
    for (Py_ssize_t i = 0; ok && i < PyTuple_GET_SIZE(parts); ++i) {
        PyObject *pr = PyTuple_GET_ITEM(parts, i);
        if (!PyTuple_Check(pr) || PyTuple_GET_SIZE(pr) != 2) {
            PyErr_SetString(PyExc_TypeError, "parts must be a sequence of (mapping, keys) pairs");
            ok = false;
            break;
        }
        PyTuple_SET_ITEM(flat, 2 * i, Py_NewRef(PyTuple_GET_ITEM(pr, 0)));
        PyTuple_SET_ITEM(flat, 2 * i + 1, Py_NewRef(PyTuple_GET_ITEM(pr, 1)));
    }
    if (ok)
        res = C_API.mapped_bytes(&PyTuple_GET_ITEM(head, 0), PyTuple_GET_SIZE(head), &PyTuple_GET_ITEM(flat, 0),
                                 PyTuple_GET_SIZE(parts));
    Py_DECREF(head);
    Py_XDECREF(parts);
    Py_XDECREF(flat);
    return res;
}

PyObject *py_lines_bytes(PyObject *, PyObject *rows) { return C_API.lines_bytes(rows); }

PyMethodDef methods[] = {
    {"csv_line", csv_line, METH_O, "csv_line(row) -> one CSV line (newline included) of a sequence of cells"},
    {"csv_lines", csv_lines, METH_O, "csv_lines(rows) -> the CSV lines of a sequence of rows, joined"},
    {"csv_line_mapped", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(csv_line_mapped)),
     METH_FASTCALL,
     "csv_line_mapped(head, parts) -> the line of (*head, *(m[k] for m, keys in parts for k in keys))"},
    {"mapped_bytes", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(py_mapped_bytes)),
     METH_FASTCALL, "mapped_bytes(head, parts) -> the C API's bytes of csv_line_mapped's line, for the tests"},
    {"lines_bytes", py_lines_bytes, METH_O, "lines_bytes(rows) -> the C API's bytes of csv_lines' text, for the tests"},
    {"float_repr", float_repr, METH_O, "float_repr(x) -> repr(float(x)), for the tests"},
    {"float_repr_tochars", float_repr_tochars, METH_O,
     "float_repr_tochars(x) -> repr(float(x)) from std::to_chars' digits (the former way), for the tests"},
    {"floats_differ", floats_differ, METH_O,
     "floats_differ(doubles) -> indices where the text is not std::to_chars' (a buffer of doubles), for the tests"},
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csvrow", "CSV lines of log rows (sim/_csvrow.cc).",
                      -1, methods, nullptr, nullptr, nullptr, nullptr};

}  // namespace

PyMODINIT_FUNC PyInit__csvrow(void) {
    PyObject *m = PyModule_Create(&module);
    if (m == nullptr) return nullptr;
    PyObject *cap = PyCapsule_New(const_cast<csvrow_api *>(&C_API), CSVROW_API_NAME, nullptr);
    if (cap == nullptr || PyModule_AddObject(m, "C_API", cap) < 0) {
        Py_XDECREF(cap);
        Py_DECREF(m);
        return nullptr;
    }
    return m;
}
