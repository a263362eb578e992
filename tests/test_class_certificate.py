"""The certificate of a synthesis carries a class bound and states it in words and numbers."""

from __future__ import annotations

import math

from linkage_micp.bounds import ClassBound, ClassStatement
from linkage_micp.synthesis import Certificate


def _bound(lower: float, complete: bool) -> ClassBound:
    return ClassBound(ClassStatement(4, 3, 10, 1.5, 0.1, math.sin(math.radians(5))), lower, 0.02, None, 1234, 5.0,
                      complete, ())


def test_the_statement_names_the_class_and_the_bound():
    text = Certificate(None, None, None, math.inf, _bound(0.0016, True)).statement
    assert text.startswith("no MICP bound")
    assert "no linkage with at most 4 nodes" in text and "sum_sq below 0.0016" in text
    assert "rms_rel 0.01265" in text and "search complete" in text and "1234 boxes" in text


def test_an_incomplete_search_says_its_bound_is_the_open_boxes_minimum():
    certificate = Certificate(None, None, None, math.inf, _bound(0.0, False))
    assert "stopped early" in certificate.class_statement


def test_without_a_class_bound_the_statement_is_the_micp_one():
    certificate = Certificate(None, None, None, math.inf)
    assert certificate.class_statement is None and certificate.statement.startswith("no MICP bound")
