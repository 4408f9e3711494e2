"""Four-lane copies of CasADi's generated code: :func:`vectorize` rewrites the straight-line
statements of one SX function's C code to evaluate four points at once, one per lane of a vector
of four doubles (GCC and Clang vector extensions; ``v4_head.h``), with the scalar code's IEEE
operation in each lane, in the same order: each lane gives the scalar call's bits.  The kernels of
:mod:`ftplan.solver.native.compiled` built with ``vector=True`` carry such a copy;
:func:`rules_key` is what their cache key hashes of the rules."""

from __future__ import annotations

import re

from ftplan.solver.native.sources import native_source

__all__ = ["rules_key", "vectorize"]

#: the lane type of :func:`vectorize` (GCC and Clang vector extensions): four doubles, and the
#: integer vector of the same size that a lane-wise comparison returns (-1 true, 0 false)
_V4_HEAD = native_source("v4_head.h")
#: part of the cache key of the four-lane kernels: raise it whenever :func:`vectorize` changes in a
#: way its rules and header do not show (the key hashes those two)
_V4_VERSION = 1
_ID = r"a\d+"
_NUM = r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?"
#: functions of one argument (libm's, and CasADi's ``casadi_fabs`` of the generated file), called
#: lane by lane: the same calls as the scalar code
_LANE_FNS = frozenset(
    {"sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "fabs", "floor", "ceil", "casadi_fabs"}
)
#: (statement of CasADi's generated SX code, its four-lane form); the lane form performs, in each
#: lane, the IEEE operation the statement performs: + - * / and negation are lane-wise and
#: correctly rounded; a comparison gives 1.0 or 0.0 (C's int result, converted); ``!x`` is
#: ``x == 0``; ``c ? x : 0`` keeps x's bits where ``c != 0`` (NaN counts as true, as in C), else
#: +0.0; ``casadi_sq(x)`` is ``x * x`` (its definition)
_CALL = re.compile(rf"({_ID})=([a-z_]+)\(({_ID})\);")
_V4_RULES: list[tuple[re.Pattern, str]] = [
    (re.compile(rf"({_ID})=\(({_ID})([-+*/])({_ID})\);"), r"\1=(\2\3\4);"),
    (re.compile(rf"({_ID})=casadi_sq\(({_ID})\);"), r"\1=(\2*\2);"),
    (_CALL, r"\1=FTV_MAP(\2,\3);"),
    (re.compile(rf"({_ID})=\(({_ID})(<|<=|==|!=)({_ID})\);"), r"\1=FTV_B(\2\3\4);"),
    (re.compile(rf"({_ID})=\(!({_ID})\);"), r"\1=FTV_B(\2==0);"),
    (re.compile(rf"({_ID})=\(-({_ID})\);"), r"\1=(-\2);"),
    (re.compile(rf"({_ID})=\(({_ID})\?({_ID}):0\);"), r"\1=(ftv4)((ftv4i)\3&(\2!=0));"),
    (re.compile(rf"({_ID})=({_NUM});"), r"\1=FTV_C(\2);"),
    (re.compile(rf"({_ID})=({_ID});"), r"\1=\2;"),
    (re.compile(rf"({_ID})=arg\[(\d+)\]\? arg\[\2\]\[(\d+)\] : 0;"), r"\1=FTV_IN(\2,\3);"),
    (re.compile(rf"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=({_ID});"), r"FTV_OUT(\1,\2,\3);"),
    (re.compile(r"return 0;"), r"return 0;"),
]


def vectorize(source: str) -> str | None:
    """The generated function of ``source`` (CasADi's C code of one SX function) rewritten to
    evaluate four points at once, one per lane of a vector of four doubles, or None when the code
    holds anything but the straight-line statements of :data:`_V4_RULES` (the batch then calls the
    scalar function for every point).

    The result defines ``static int ftplan_v4(base_arg, base_res, astride, rstride, k)``, which
    writes the outputs of points k..k+3 exactly as four scalar calls would (input i of point k at
    ``base_arg[i] + k astride[i]``).  Every lane performs the scalar code's IEEE operations in the
    same order, and the kernels are compiled without contraction or reassociation, so each lane's
    bits are the scalar call's (tests/solver/native/test_compiled.py compares them on random, huge and non-finite
    inputs).  What it saves is instruction count: the four points share each instruction."""
    if source.count("static int casadi_f") != 1 or "static int casadi_f0(" not in source:
        return None
    i = source.index("static int casadi_f0(")
    j = source.find("\n}\n", i)
    if j < 0:
        return None
    out = []
    for line in source[i:j].splitlines()[1:]:
        s = line.strip()
        if not s:
            continue
        if s.startswith("casadi_real a") and s.endswith(";") and re.fullmatch(rf"casadi_real {_ID}(, {_ID})*;", s):
            out.append("  ftv4 " + s[len("casadi_real ") :])
            continue
        for rx, form in _V4_RULES:
            m = rx.fullmatch(s)
            if m:
                if rx is _CALL and m[2] not in _LANE_FNS:
                    return None
                out.append("  " + m.expand(form))
                break
        else:
            return None
    head = (
        "static int ftplan_v4(const casadi_real** base_arg, casadi_real** base_res, const casadi_int* astride,"
        " const casadi_int* rstride, casadi_int k) {"
    )
    return _V4_HEAD + head + "\n" + "\n".join(out) + "\n}\n"


def rules_key() -> str:
    """The part of a four-lane kernel's cache key that this module contributes: :data:`_V4_VERSION`,
    the lane header, the rules of :data:`_V4_RULES` and the lane-wise functions (a change to any of
    them names new artefacts)."""
    return f"{_V4_VERSION}" + _V4_HEAD + repr([(rx.pattern, form) for rx, form in _V4_RULES]) + repr(sorted(_LANE_FNS))
