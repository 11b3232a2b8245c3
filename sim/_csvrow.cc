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

// Append repr(x) of a finite or non-finite double.
void append_float(std::string &out, double x) {
    if (std::isnan(x)) {
        out += "nan";
        return;
    }
    if (std::isinf(x)) {
        out += x < 0 ? "-inf" : "inf";
        return;
    }
    if (x == 0.0) {
        out += std::signbit(x) ? "-0.0" : "0.0";
        return;
    }
    char buf[40];
    std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::scientific);
    // buf: [-]d[.ddd]e[+-]XX[X]
    const char *p = buf, *end = r.ptr;
    bool neg = false;
    if (*p == '-') {
        neg = true;
        ++p;
    }
    char digits[24];
    int nd = 0;
    const char *q = p;
    while (q < end && *q != 'e') {
        if (*q != '.') digits[nd++] = *q;
        ++q;
    }
    int exp10 = 0;
    if (q < end) {             // 'e'
        ++q;
        bool eneg = *q == '-';
        ++q;
        while (q < end) exp10 = exp10 * 10 + (*q++ - '0');
        if (eneg) exp10 = -exp10;
    }
    int decpt = exp10 + 1;     // digits d1 d2 ... with the point after decpt of them
    if (neg) out += '-';
    if (decpt > -4 && decpt <= 16) {
        if (decpt <= 0) {
            out += "0.";
            out.append(-decpt, '0');
            out.append(digits, nd);
        } else if (decpt >= nd) {
            out.append(digits, nd);
            out.append(decpt - nd, '0');
            out += ".0";
        } else {
            out.append(digits, decpt);
            out += '.';
            out.append(digits + decpt, nd - decpt);
        }
        return;
    }
    out += digits[0];
    if (nd > 1) {
        out += '.';
        out.append(digits + 1, nd - 1);
    }
    int e = decpt - 1;
    out += 'e';
    out += e < 0 ? '-' : '+';
    if (e < 0) e = -e;
    char eb[8];
    int n = snprintf(eb, sizeof eb, "%02d", e);
    out.append(eb, n);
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
    return PyUnicode_DecodeUTF8(out.data(), (Py_ssize_t)out.size(), "strict");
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
    {"float_repr", float_repr, METH_O, "float_repr(x) -> repr(float(x)), for the tests"},
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csvrow", "CSV lines of log rows (sim/_csvrow.cc).",
                      -1, methods, nullptr, nullptr, nullptr, nullptr};

}  // namespace

PyMODINIT_FUNC PyInit__csvrow(void) { return PyModule_Create(&module); }
