"""Every published Section 4 cell, one test id per cell; known differences at stated tolerances."""

import pytest

from zvshape_ros.shaping import paper

PUB = paper.published()


@pytest.fixture(scope="module")
def records(paper_cells):
    recs, _ = paper_cells
    return {(r["zeta"], r["use"], r["unshaped"], r["method"], r["metric"]): r for r in recs}


def _id(key):
    return "-".join(str(k) for k in key)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("key", sorted(PUB, key=str), ids=_id)
def test_published_cell(key, records):
    rec = records[key]
    value, pub = rec["value"], rec["paper"]
    metric = key[-1]
    if key in paper.KNOWN_DIFFERENCES:
        wide, reason = paper.KNOWN_DIFFERENCES[key]
        assert reason
        if metric == "sign_changes":
            assert value == 4 and pub == 6  # the documented difference, exactly
        elif metric == "lower_up_to":
            assert 0.02 < abs(value - pub) <= wide
        else:
            assert abs(value - pub) > paper.tolerance(pub)  # still a difference, else drop the entry
            assert abs(value - pub) <= wide * abs(pub)
        return
    if metric == "sign_changes":
        assert value == pub
    elif metric == "lower_up_to":
        if pub is None:
            assert value is None
        else:
            assert value == pytest.approx(pub, abs=0.02)
    else:
        assert abs(value - pub) <= paper.tolerance(pub), (value, pub)


def test_text_crossings_fig12():
    """Sec. 4.1: 'lower up to 1.23 s or 1.33 s depending on the method' (velocity, versine, 0.2)."""
    per, overall, _, _ = paper.lower_up_to(0.2, "velocity", "versine")
    assert overall == pytest.approx(1.23, abs=0.02)
    assert per["zv"] == pytest.approx(1.33, abs=0.02)


def test_negative_zv_reading_selected_by_table1():
    """Table 1 picks the 1, -2, 2 reading: the unity-magnitude one misses by a factor ~2."""
    pub = paper.TABLE1[(0.0, "displacement")]["versine"][1]
    ours = paper.xmax("zv_negative", 0.0, "displacement", "versine", unshaped_duration=0.2)
    other = paper.xmax("zv_negative_unity", 0.0, "displacement", "versine", unshaped_duration=0.2)
    assert abs(ours - pub) <= paper.tolerance(pub)
    assert abs(other - pub) > 0.3 * pub
