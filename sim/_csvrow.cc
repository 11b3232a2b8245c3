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
// The shortest digits come from common/_shortest.h (Ryu's algorithm, written
// out with its tables, common/_ryu_tables.h), Python's from David Gay's dtoa in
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
#include "../common/_dictwalk.h"
#include "../common/_shortest.h"

namespace {

// Write repr(x) of a finite or non-finite double at w (room for 32 chars);
// returns the end.  write_time: the same text, for a cell that is usually a
// time (a line's first cell, a ping's t: their digits found as thousandths
// first, common/_shortest.h phx_thousandths).
char *write_float(char *w, double x) { return phx_write_repr_as(w, x, 0); }
char *write_time(char *w, double x) { return phx_write_repr_as(w, x, 1); }

// write_float as it was written before common/_shortest.h, on std::to_chars'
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

// Append repr(x) of a finite or non-finite double (at most 24 chars);
// append_time: for a cell that is usually a time (write_time).
void append_float(Text &out, double x) {
    char *w = out.tail(32);
    if (w != nullptr) out.commit(write_float(w, x));
}

void append_time(Text &out, double x) {
    char *w = out.tail(32);
    if (w != nullptr) out.commit(write_time(w, x));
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

// A dict's layout learned for a keys tuple (append_mapped): the dict's keys
// in its order (the very objects), and for each of the tuple's keys its
// place among them. A dict of the same size with the same key objects in the
// same places holds each of the tuple's keys at its learned place, so one
// walk over it (PyDict_Next) finds every cell's value without a lookup each.
// Learned from the first exact dict with all the keys, for at most
// N_MAPPED keys tuples (the world's two); anything else is looked up.
struct Mapped {
    PyObject *keys;               // the keys tuple (strong reference)
    Py_ssize_t n;                 // the dict's size
    PyObject **dict_keys;         // its n keys in order (strong references)
    Py_ssize_t *at;               // the place of keys[i] among them
};
constexpr int N_MAPPED = 8;
constexpr Py_ssize_t MAX_MAPPED_DICT = 64;
Mapped mapped[N_MAPPED];
int n_mapped = 0;

const Mapped *mapped_of(PyObject *keys) {
    for (int i = 0; i < n_mapped; ++i)
        if (mapped[i].keys == keys) return &mapped[i];
    return nullptr;
}

// learn m's layout for keys (m an exact dict holding every key); quietly
// nothing when the table is full or something does not fit
void learn_mapped(PyObject *m, PyObject *keys) {
    Py_ssize_t n = PyDict_GET_SIZE(m), nk = PyTuple_GET_SIZE(keys), pos = 0, j = 0;
    if (n_mapped >= N_MAPPED || n > MAX_MAPPED_DICT || mapped_of(keys) != nullptr) return;
    PyObject **dk = static_cast<PyObject **>(PyMem_Malloc(sizeof(PyObject *) * (n ? n : 1)));
    Py_ssize_t *at = static_cast<Py_ssize_t *>(PyMem_Malloc(sizeof(Py_ssize_t) * (nk ? nk : 1)));
    PyObject *k, *v;
    if (dk == nullptr || at == nullptr) goto fail;
    while (j < n && PyDict_Next(m, &pos, &k, &v)) dk[j++] = k;
    if (j != n) goto fail;
    for (Py_ssize_t i = 0; i < nk; ++i) {     // each key of the tuple by identity among them
        at[i] = -1;
        for (Py_ssize_t q = 0; q < n && at[i] < 0; ++q)
            if (dk[q] == PyTuple_GET_ITEM(keys, i)) at[i] = q;
        if (at[i] < 0) goto fail;              // an equal key of another object: look it up
    }
    for (Py_ssize_t q = 0; q < n; ++q) Py_INCREF(dk[q]);
    Py_INCREF(keys);
    mapped[n_mapped++] = Mapped{keys, n, dk, at};
    return;
fail:
    PyMem_Free(dk);
    PyMem_Free(at);
}

// The cells of a line, gathered before any is formatted (as the Python
// formatter makes the row first): new references, in order.
class Cells {
  public:
    Cells() : v_(local_), n_(0), cap_(sizeof local_ / sizeof local_[0]) {}
    ~Cells() {
        for (Py_ssize_t i = 0; i < n_; ++i) Py_DECREF(v_[i]);
        if (v_ != local_) PyMem_Free(v_);
    }
    Cells(const Cells &) = delete;
    Cells &operator=(const Cells &) = delete;
    Py_ssize_t size() const { return n_; }
    PyObject *operator[](Py_ssize_t i) const { return v_[i]; }
    // take a new reference (false, with MemoryError, when there is no room)
    bool push(PyObject *o) {
        if (n_ == cap_) {
            Py_ssize_t cap = 2 * cap_;
            PyObject **v = static_cast<PyObject **>(v_ == local_ ? PyMem_Malloc(sizeof(PyObject *) * cap)
                                                                 : PyMem_Realloc(v_, sizeof(PyObject *) * cap));
            if (v == nullptr) {
                Py_DECREF(o);
                PyErr_NoMemory();
                return false;
            }
            if (v_ == local_) std::memcpy(v, local_, sizeof local_);
            v_ = v;
            cap_ = cap;
        }
        v_[n_++] = o;
        return true;
    }

  private:
    PyObject *local_[64];
    PyObject **v_;
    Py_ssize_t n_, cap_;
};

// m's cells for keys through its learned layout L: true when m has it (the
// values pushed), false when not (nothing pushed); -1 on error. The pairs
// are read as the dict's entries where it has that shape
// (common/_dictwalk.h), else with PyDict_Next: the same pairs in order.
int gather_walk(Cells &cells, const Mapped *L, PyObject *m) {
    PyObject *vals[MAX_MAPPED_DICT];
    Py_ssize_t pos = 0, q = 0;
    PyObject *k, *v;
    if (PyDict_GET_SIZE(m) != L->n) return 0;
    Py_ssize_t nk = PyTuple_GET_SIZE(L->keys);
    int stride;
    if (PyObject *const *e = phx_dict_pairs(m, L->n, &stride)) {
        for (q = 0; q < L->n; ++q)
            if (e[q * stride] != L->dict_keys[q]) return 0;
        for (Py_ssize_t i = 0; i < nk; ++i)
            if (!cells.push(Py_NewRef(e[L->at[i] * stride + 1]))) return -1;
        return 1;
    }
    while (PyDict_Next(m, &pos, &k, &v)) {      // no Python code runs in the walk
        if (q >= L->n || k != L->dict_keys[q]) return 0;
        vals[q++] = v;
    }
    if (q != L->n) return 0;
    for (Py_ssize_t i = 0; i < nk; ++i)
        if (!cells.push(Py_NewRef(vals[L->at[i]]))) return -1;
    return 1;
}

// Gather the cells m[k] for the keys k of `keys` (a tuple); false on error
// (a KeyError names a missing key, as m[k] would).
bool gather_mapped(Cells &cells, PyObject *m, PyObject *keys) {
    if (!PyTuple_Check(keys)) {
        PyErr_SetString(PyExc_TypeError, "the keys must be a tuple");
        return false;
    }
    Py_ssize_t n = PyTuple_GET_SIZE(keys);
    bool exact = PyDict_CheckExact(m) && PyTuple_CheckExact(keys);
    const Mapped *L = exact ? mapped_of(keys) : nullptr;
    if (L != nullptr) {
        int got = gather_walk(cells, L, m);
        if (got != 0) return got > 0;
    }
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *k = PyTuple_GET_ITEM(keys, i);
        PyObject *v;
        if (PyDict_CheckExact(m)) {
            v = PyDict_GetItemWithError(m, k);     // borrowed, held at once
            if (v == nullptr) {
                if (!PyErr_Occurred()) PyErr_SetObject(PyExc_KeyError, k);
                return false;
            }
            Py_INCREF(v);
        } else {
            v = PyObject_GetItem(m, k);
            if (v == nullptr) return false;
        }
        if (!cells.push(v)) return false;
    }
    if (exact && L == nullptr && n > 0) learn_mapped(m, keys);   // every key was found: learn where
    return true;
}

// The text of the double last written in each of the first N_MEMO cells of
// the mapped lines: repr is a function of the double's bits, so a cell whose
// double has the bits of the one above it (the last line's, in that cell) or
// of the cell just before it is copied from here, not formatted again (the
// telemetry row's heading command, the second thruster's volts, the
// current's zeros: docs/PERFORMANCE.md 21.eng). Any line's cells may be
// kept here (a cell holds the bits and their text, whichever line wrote
// it): the same bits always have the same text. Used under the GIL.
struct FloatMemo {
    uint64_t bits;
    unsigned char n;          // the text's length; 0: nothing kept
    char text[32];
};
constexpr Py_ssize_t N_MEMO = 64;
FloatMemo memo_mapped[N_MEMO];

// Append repr(x) for cell i of a mapped line, through memo_mapped (i < N_MEMO).
void append_float_memo(Text &out, double x, Py_ssize_t i) {
    uint64_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    FloatMemo &m = memo_mapped[i];
    const FloatMemo *from = m.n != 0 && m.bits == bits ? &m
                            : i > 0 && memo_mapped[i - 1].n != 0 && memo_mapped[i - 1].bits == bits ? &memo_mapped[i - 1]
                                                                                                 : nullptr;
    char *w = out.tail(32);
    if (w == nullptr) return;
    if (from != nullptr) {
        std::memcpy(w, from->text, sizeof from->text);      // (the 32 bytes at once: room was made)
        out.commit(w + from->n);
        if (from != &m) m = *from;
        return;
    }
    char *end = i == 0 ? write_time(w, x) : write_float(w, x);     // a line's first cell: its time
    out.commit(end);
    m.bits = bits;
    m.n = (unsigned char)(end - w);
    std::memcpy(m.text, w, sizeof m.text);                  // (32 bytes at once: the text and what follows)
}

// The mapped line of head[0..nh-1] and the (mapping, keys) pairs laid out
// flat: every cell gathered first, then each formatted, comma-separated, and
// the newline. A cell that is not an exact float forgets its memo_mapped
// text (so that a later cell does not take it for its left neighbour's).
bool mapped_text(Text &out, PyObject *const *head, Py_ssize_t nh, PyObject *const *pairs, Py_ssize_t np) {
    Cells cells;
    for (Py_ssize_t i = 0; i < nh; ++i)
        if (!cells.push(Py_NewRef(head[i]))) return false;
    for (Py_ssize_t i = 0; i < np; ++i)
        if (!gather_mapped(cells, pairs[2 * i], pairs[2 * i + 1])) return false;
    for (Py_ssize_t i = 0; i < cells.size(); ++i) {
        if (i) out += ',';
        PyObject *v = cells[i];
        if (i < N_MEMO && PyFloat_CheckExact(v)) {
            append_float_memo(out, PyFloat_AS_DOUBLE(v), i);
            continue;
        }
        if (i < N_MEMO) memo_mapped[i].n = 0;
        if (!append_cell(out, v)) return false;
    }
    out += '\n';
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
    Py_ssize_t nh = PySequence_Fast_GET_SIZE(head), np = PySequence_Fast_GET_SIZE(parts);
    PyObject **ps = PySequence_Fast_ITEMS(parts);
    PyObject **flat = static_cast<PyObject **>(PyMem_Malloc(sizeof(PyObject *) * (2 * np + 1)));
    bool ok = flat != nullptr;
    if (!ok) PyErr_NoMemory();
    for (Py_ssize_t i = 0; i < np && ok; ++i) {
        if (!PyTuple_Check(ps[i]) || PyTuple_GET_SIZE(ps[i]) != 2) {
            PyErr_SetString(PyExc_TypeError, "parts must be a sequence of (mapping, keys) pairs");
            ok = false;
            break;
        }
        flat[2 * i] = PyTuple_GET_ITEM(ps[i], 0);        // held by parts (held here)
        flat[2 * i + 1] = PyTuple_GET_ITEM(ps[i], 1);
    }
    Text out;
    ok = ok && mapped_text(out, PySequence_Fast_ITEMS(head), nh, flat, np);
    PyMem_Free(flat);
    Py_DECREF(head);
    Py_DECREF(parts);
    if (!ok) return nullptr;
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
// times_differ(xs): the same for write_time against write_float (the
// thousandths' digits against Ryu's).
PyObject *texts_differ(PyObject *buf, char *(*one)(char *, double), char *(*other)(char *, double)) {
    Py_buffer view;
    if (PyObject_GetBuffer(buf, &view, PyBUF_CONTIG_RO) < 0) return nullptr;
    PyObject *out = PyList_New(0);
    const double *xs = static_cast<const double *>(view.buf);
    Py_ssize_t n = view.len / (Py_ssize_t)sizeof(double);
    for (Py_ssize_t i = 0; out != nullptr && i < n; ++i) {
        char a[32], b[32];
        size_t na = size_t(one(a, xs[i]) - a), nb = size_t(other(b, xs[i]) - b);
        if (na == nb && std::memcmp(a, b, na) == 0) continue;
        PyObject *ix = PyLong_FromSsize_t(i);
        if (ix == nullptr || PyList_Append(out, ix) < 0) Py_CLEAR(out);
        Py_XDECREF(ix);
    }
    PyBuffer_Release(&view);
    return out;
}

PyObject *floats_differ(PyObject *, PyObject *buf) { return texts_differ(buf, write_float, write_float_tochars); }
PyObject *times_differ(PyObject *, PyObject *buf) { return texts_differ(buf, write_time, write_float); }

// -- LineBuffer: a log's lines not yet handed to the OS -----------------
//
// sim.csvrow.LineLog's pending lines (its policy is there): `add` appends the
// bytes of one write and says whether the log is due (`flush_every` writes
// pending); `write_to(raw_write)` hands every pending byte to the file's raw
// write (FileIO.write), the rest again after a short write, and drops from
// the front only what the write took, so an exception (a signal's handler
// raising inside the write) leaves the unwritten lines pending for the next
// flush. Only whole writes are added, so the file holds whole lines between
// flushes. The C API (sim/_csvrow_api.h) formats a line straight into it.
// The reference is csvrow.LineBufferPython (PHOENIX_CSV_COMPILED=0).

struct LineBuffer {
    PyObject_HEAD
    char *data;                 // PyMem_Malloc'd, cap bytes, len used
    Py_ssize_t len, cap;
    Py_ssize_t pending;         // writes added since the last complete write_to
    Py_ssize_t flush_every;     // >= 1
    int closed;
};


// Room for k more bytes; false with MemoryError.
bool buffer_room(LineBuffer *b, Py_ssize_t k) {
    if (k <= b->cap - b->len) return true;
    if (k > PY_SSIZE_T_MAX / 2 - b->len) {
        PyErr_NoMemory();
        return false;
    }
    Py_ssize_t cap = b->cap * 2 > b->len + k ? b->cap * 2 : b->len + k;
    if (cap < 4096) cap = 4096;
    char *d = static_cast<char *>(PyMem_Realloc(b->data, (size_t)cap));
    if (d == nullptr) {
        PyErr_NoMemory();
        return false;
    }
    b->data = d;
    b->cap = cap;
    return true;
}

// Append one write's bytes: 1 when flush_every writes are now pending, 0 if
// not, -1 with an exception (a closed buffer: ValueError, as a closed file).
int buffer_add(LineBuffer *b, const char *s, Py_ssize_t n) {
    if (b->closed) {
        PyErr_SetString(PyExc_ValueError, "I/O operation on closed file.");
        return -1;
    }
    if (!buffer_room(b, n)) return -1;
    if (n > 0) {                // (an empty write into a buffer with no storage yet: data is null)
        std::memcpy(b->data + b->len, s, (size_t)n);
        b->len += n;
    }
    if (b->pending < PY_SSIZE_T_MAX) b->pending++;
    return b->pending >= b->flush_every;
}

int buffer_add_text(PyObject *buf, const Text &out) {
    if (out.failed()) {
        PyErr_NoMemory();
        return -1;
    }
    return buffer_add(reinterpret_cast<LineBuffer *>(buf), out.data(), (Py_ssize_t)out.size());
}

// Every pending byte to raw_write (LineLog's `_raw_write`), as LineLog.write
// wrote its text before: the rest again after a short write, until the write
// returns None (a non-blocking file that would block: the rest is dropped, as
// then) or all is written. 0, or -1 with the write's exception, what it did
// not take still pending.
int buffer_write_to(PyObject *self, PyObject *raw_write) {
    LineBuffer *b = reinterpret_cast<LineBuffer *>(self);
    while (b->len > 0) {
        PyObject *chunk = PyBytes_FromStringAndSize(b->data, b->len);
        if (chunk == nullptr) return -1;
        PyObject *n = PyObject_CallOneArg(raw_write, chunk);
        Py_DECREF(chunk);
        if (n == nullptr) return -1;
        if (n == Py_None) {         // `while n is not None and ...`
            Py_DECREF(n);
            b->len = 0;
            break;
        }
        Py_ssize_t k = PyLong_AsSsize_t(n);
        Py_DECREF(n);
        if (k == -1 && PyErr_Occurred()) return -1;
        if (k >= b->len) {
            b->len = 0;
            break;
        }
        if (k > 0) {
            std::memmove(b->data, b->data + k, (size_t)(b->len - k));
            b->len -= k;
        }
    }
    b->pending = 0;
    return 0;
}

// The C API's: one mapped line (csv_line_mapped's text) added.
int buffer_mapped(PyObject *buf, PyObject *const *head, Py_ssize_t nh, PyObject *const *pairs, Py_ssize_t np) {
    Text out;
    if (!mapped_text(out, head, nh, pairs, np)) return -1;
    return buffer_add_text(buf, out);
}

// The C API's: csv_lines(rows)' text added as one write.
int buffer_lines(PyObject *buf, PyObject *rows) {
    Text out;
    if (!lines_text(rows, out)) return -1;
    return buffer_add_text(buf, out);
}

// The C API's: the sonar lines of a tick's pings, csv_lines of
// [(p[0], p[1], p[2], 1 if p[2] > 0 else 0) for p in pings] (what
// sim.service.SimService.step writes), added as one write without the rows
// made, when pings is a non-empty exact list of exact tuples whose first three
// items are exact floats: then nothing here can run Python code, and the
// cells' text is the rows'. 1 or 0 as buffer_add, -1 with an exception, -2
// (nothing added, no exception) for pings of any other shape: the caller
// makes the rows and calls buffer_lines.
int buffer_pings(PyObject *buf, PyObject *pings) {
    if (!PyList_CheckExact(pings) || PyList_GET_SIZE(pings) == 0) return -2;
    const Py_ssize_t n = PyList_GET_SIZE(pings);
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *p = PyList_GET_ITEM(pings, i);
        if (!PyTuple_CheckExact(p) || PyTuple_GET_SIZE(p) < 3) return -2;
        for (int j = 0; j < 3; ++j)
            if (!PyFloat_CheckExact(PyTuple_GET_ITEM(p, j))) return -2;
    }
    Text out;
    out.reserve(80 * (size_t)n);
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *p = PyList_GET_ITEM(pings, i);
        const double range = PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 2));
        append_time(out, PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, 0)));      // the ping's t
        for (int j = 1; j < 3; ++j) {
            out += ',';
            append_float(out, PyFloat_AS_DOUBLE(PyTuple_GET_ITEM(p, j)));
        }
        out += ',';
        out += range > 0 ? '1' : '0';           // a NaN: not > 0, as in Python
        out += '\n';
    }
    return buffer_add_text(buf, out);
}

PyObject *LineBuffer_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    static const char *kwlist[] = {"flush_every", nullptr};
    Py_ssize_t every = 1;
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "|n:LineBuffer", const_cast<char **>(kwlist), &every))
        return nullptr;
    if (every < 1) {
        PyErr_Format(PyExc_ValueError, "flush_every must be >= 1, got %zd", every);
        return nullptr;
    }
    LineBuffer *b = reinterpret_cast<LineBuffer *>(type->tp_alloc(type, 0));
    if (b == nullptr) return nullptr;
    b->data = nullptr;
    b->len = b->cap = b->pending = 0;
    b->flush_every = every;
    b->closed = 0;
    return reinterpret_cast<PyObject *>(b);
}

void LineBuffer_dealloc(PyObject *self) {
    LineBuffer *b = reinterpret_cast<LineBuffer *>(self);
    PyTypeObject *tp = Py_TYPE(self);
    PyMem_Free(b->data);
    tp->tp_free(self);
    Py_DECREF(tp);              // a heap type: each instance holds a reference to it
}

PyObject *LineBuffer_add(PyObject *self, PyObject *data) {
    if (!PyBytes_Check(data)) {
        PyErr_Format(PyExc_TypeError, "add() takes bytes, not %.100s", Py_TYPE(data)->tp_name);
        return nullptr;
    }
    int due = buffer_add(reinterpret_cast<LineBuffer *>(self), PyBytes_AS_STRING(data), PyBytes_GET_SIZE(data));
    if (due < 0) return nullptr;
    return PyBool_FromLong(due);
}

PyObject *LineBuffer_write_to(PyObject *self, PyObject *raw_write) {
    if (buffer_write_to(self, raw_write) < 0) return nullptr;
    Py_RETURN_NONE;
}

PyObject *LineBuffer_close(PyObject *self, PyObject *) {
    reinterpret_cast<LineBuffer *>(self)->closed = 1;
    Py_RETURN_NONE;
}

PyObject *LineBuffer_pending_bytes(PyObject *self, PyObject *) {
    LineBuffer *b = reinterpret_cast<LineBuffer *>(self);
    return PyBytes_FromStringAndSize(b->data, b->len);
}

PyObject *LineBuffer_get_every(PyObject *self, void *) {
    return PyLong_FromSsize_t(reinterpret_cast<LineBuffer *>(self)->flush_every);
}

int LineBuffer_set_every(PyObject *self, PyObject *v, void *) {
    if (v == nullptr) {
        PyErr_SetString(PyExc_AttributeError, "flush_every cannot be deleted");
        return -1;
    }
    Py_ssize_t every = PyNumber_AsSsize_t(v, PyExc_OverflowError);
    if (every == -1 && PyErr_Occurred()) return -1;
    if (every < 1) {
        PyErr_Format(PyExc_ValueError, "flush_every must be >= 1, got %zd", every);
        return -1;
    }
    reinterpret_cast<LineBuffer *>(self)->flush_every = every;
    return 0;
}

PyObject *LineBuffer_get_pending(PyObject *self, void *) {
    return PyLong_FromSsize_t(reinterpret_cast<LineBuffer *>(self)->pending);
}

PyObject *LineBuffer_get_closed(PyObject *self, void *) {
    return PyBool_FromLong(reinterpret_cast<LineBuffer *>(self)->closed);
}

PyMethodDef LineBuffer_methods[] = {
    {"add", LineBuffer_add, METH_O,
     "add(data) -> True when flush_every writes are pending: one write's bytes appended"},
    {"write_to", LineBuffer_write_to, METH_O,
     "write_to(raw_write): every pending byte handed to raw_write (short writes: the rest again)"},
    {"close", LineBuffer_close, METH_NOARGS, "close(): later adds raise ValueError"},
    {"pending_bytes", LineBuffer_pending_bytes, METH_NOARGS, "pending_bytes() -> the bytes not yet written"},
    {nullptr, nullptr, 0, nullptr},
};

PyGetSetDef LineBuffer_getset[] = {
    {"flush_every", LineBuffer_get_every, LineBuffer_set_every,
     "writes pending that make the log due (>= 1; 1: each write at once)", nullptr},
    {"pending", LineBuffer_get_pending, nullptr, "writes added since the last write_to", nullptr},
    {"closed", LineBuffer_get_closed, nullptr, "whether close() was called", nullptr},
    {nullptr, nullptr, nullptr, nullptr, nullptr},
};

PyType_Slot LineBuffer_slots[] = {
    {Py_tp_doc, const_cast<char *>("LineBuffer(flush_every=1): a log's lines not yet handed to the OS "
                                   "(sim.csvrow.LineLog's)")},
    {Py_tp_new, reinterpret_cast<void *>(LineBuffer_new)},
    {Py_tp_dealloc, reinterpret_cast<void *>(LineBuffer_dealloc)},
    {Py_tp_methods, LineBuffer_methods},
    {Py_tp_getset, LineBuffer_getset},
    {0, nullptr},
};

PyType_Spec LineBuffer_spec = {"sim._csvrow.LineBuffer", sizeof(LineBuffer), 0, Py_TPFLAGS_DEFAULT, LineBuffer_slots};

// the type, made once by the module's init (a heap type, never freed: the
// module holds it and C_API points to it)
PyTypeObject *LineBufferType = nullptr;

// -- the C API (sim/_csvrow_api.h): the same text as bytes ---------------

PyObject *to_bytes(const Text &out) {
    if (out.failed()) return PyErr_NoMemory();
    return PyBytes_FromStringAndSize(out.data(), (Py_ssize_t)out.size());
}

// csv_line_mapped's line of head[0..nh-1] and the (mapping, keys) pairs laid
// out flat, as bytes; formatted by the same functions in the same order.
PyObject *mapped_bytes(PyObject *const *head, Py_ssize_t nh, PyObject *const *pairs, Py_ssize_t np) {
    Text out;
    if (!mapped_text(out, head, nh, pairs, np)) return nullptr;
    return to_bytes(out);
}

// csv_lines(rows) as bytes.
PyObject *lines_bytes(PyObject *rows) {
    Text out;
    if (!lines_text(rows, out)) return nullptr;
    return to_bytes(out);
}

// buffer_type is set by the module's init, before the capsule is made
csvrow_api C_API = {mapped_bytes, lines_bytes, nullptr, buffer_mapped, buffer_lines, buffer_write_to,
                     buffer_pings};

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
// For the tests: buffer_pings(buf, pings) -> True / False (added; due or not),
// None (not the usual shape: nothing added).
PyObject *py_buffer_pings(PyObject *, PyObject *const *args, Py_ssize_t nargs) {
    if (nargs != 2 || !Py_IS_TYPE(args[0], LineBufferType)) {
        PyErr_SetString(PyExc_TypeError, "buffer_pings(buf, pings) takes a LineBuffer and the pings");
        return nullptr;
    }
    int r = buffer_pings(args[0], args[1]);
    if (r == -1) return nullptr;
    if (r == -2) Py_RETURN_NONE;
    return PyBool_FromLong(r);
}


PyMethodDef methods[] = {
    {"csv_line", csv_line, METH_O, "csv_line(row) -> one CSV line (newline included) of a sequence of cells"},
    {"csv_lines", csv_lines, METH_O, "csv_lines(rows) -> the CSV lines of a sequence of rows, joined"},
    {"csv_line_mapped", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(csv_line_mapped)),
     METH_FASTCALL,
     "csv_line_mapped(head, parts) -> the line of (*head, *(m[k] for m, keys in parts for k in keys))"},
    {"mapped_bytes", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(py_mapped_bytes)),
     METH_FASTCALL, "mapped_bytes(head, parts) -> the C API's bytes of csv_line_mapped's line, for the tests"},
    {"lines_bytes", py_lines_bytes, METH_O, "lines_bytes(rows) -> the C API's bytes of csv_lines' text, for the tests"},
    {"buffer_pings", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(py_buffer_pings)),
     METH_FASTCALL, "buffer_pings(buf, pings) -> the C API's sonar lines added (True/False: due), None: not usual"},
    {"float_repr", float_repr, METH_O, "float_repr(x) -> repr(float(x)), for the tests"},
    {"float_repr_tochars", float_repr_tochars, METH_O,
     "float_repr_tochars(x) -> repr(float(x)) from std::to_chars' digits (the former way), for the tests"},
    {"floats_differ", floats_differ, METH_O,
     "floats_differ(doubles) -> indices where the text is not std::to_chars' (a buffer of doubles), for the tests"},
    {"times_differ", times_differ, METH_O,
     "times_differ(doubles) -> indices where a time's text is not float_repr's (a buffer of doubles), for the tests"},
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csvrow", "CSV lines of log rows (sim/_csvrow.cc).",
                      -1, methods, nullptr, nullptr, nullptr, nullptr};

}  // namespace

PyMODINIT_FUNC PyInit__csvrow(void) {
    if (LineBufferType == nullptr) {
        LineBufferType = reinterpret_cast<PyTypeObject *>(PyType_FromSpec(&LineBuffer_spec));
        if (LineBufferType == nullptr) return nullptr;
        C_API.buffer_type = LineBufferType;
    }
    PyObject *m = PyModule_Create(&module);
    if (m == nullptr) return nullptr;
    if (PyModule_AddObjectRef(m, "LineBuffer", reinterpret_cast<PyObject *>(LineBufferType)) < 0) {
        Py_DECREF(m);
        return nullptr;
    }
    PyObject *cap = PyCapsule_New(&C_API, CSVROW_API_NAME, nullptr);
    if (cap == nullptr || PyModule_AddObject(m, "C_API", cap) < 0) {
        Py_XDECREF(cap);
        Py_DECREF(m);
        return nullptr;
    }
    return m;
}
