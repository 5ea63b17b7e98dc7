"""``vsr bag play``'s topic selection and renaming (no graph needed): ros2 bag play's
``--topics``/``-e``/``--exclude-topics``/``-x`` and ``--remap``."""

from __future__ import annotations

import pytest

from vsr_evolution_pkg.graph.player import TopicFilter, _remapped, _selected, parse_remap
from vsr_sim_pkg.errors import VsrInputError

TOPICS = ["/clock", "/vsr/state", "/vsr/centre", "/vsr/metadata", "/vsr/markers",
          "/vsr/voxel_0_0/sensors", "/vsr/voxel_3_2/sensors"]  # fmt: skip
MESSAGES = [(t, "pkg/msg/T", k, b"") for k in range(2) for t in TOPICS]


def _kept(topics: TopicFilter) -> list[str]:
    keep = topics.keeps()
    return [t for t in TOPICS if keep(t)]


def test_patterns_and_the_expression_select_and_the_exclusions_win() -> None:
    assert _kept(TopicFilter()) == TOPICS
    assert _kept(TopicFilter(("/vsr/state",))) == ["/vsr/state"]
    # -e alone: only its topics; the whole name must match (not a part of it)
    assert _kept(TopicFilter((), r"/vsr/voxel_\d_\d/sensors")) == TOPICS[-2:]
    assert _kept(TopicFilter((), r"voxel")) == []
    # with patterns: either selects
    assert _kept(TopicFilter(("/vsr/state",), r"/vsr/c.*")) == ["/vsr/state", "/vsr/centre"]
    excluded = TopicFilter(exclude=("/vsr/m*", "/clock"), exclude_regex=r".*/voxel_3_\d/.*")
    assert _kept(excluded) == ["/vsr/state", "/vsr/centre", "/vsr/voxel_0_0/sensors"]


def test_a_selection_of_nothing_names_every_criterion() -> None:
    nothing = TopicFilter(("/vsr/state",), exclude_regex="/vsr/.*")
    with pytest.raises(VsrInputError, match=r"matching /vsr/state, --exclude-regex /vsr/\.\*"):
        _selected("BAG", MESSAGES, nothing, clock=False)


@pytest.mark.parametrize("flag, field", [("--regex", "regex"),
                                         ("--exclude-regex", "exclude_regex")])  # fmt: skip
def test_a_bad_expression_is_refused_in_one_line(flag: str, field: str) -> None:
    with pytest.raises(VsrInputError, match=rf"bad {flag} '/vsr/\(': not a regular expression"):
        TopicFilter(**{field: "/vsr/("}).keeps()


def test_remap_renames_topics_and_keeps_everything_else() -> None:
    remap = parse_remap(["/vsr/state:=/replay/state", "/clock:=/old_clock"])
    assert remap == {"/vsr/state": "/replay/state", "/clock": "/old_clock"}
    out = _remapped(MESSAGES, remap)
    assert [m[0] for m in out[: len(TOPICS)]] == ["/old_clock", "/replay/state", *TOPICS[2:]]
    assert [m[1:] for m in out] == [m[1:] for m in MESSAGES]
    assert _remapped(MESSAGES, {}) is MESSAGES


@pytest.mark.parametrize("rule", ["/vsr/state", "/vsr/state:=", "vsr/state:=/a", "/a:=b"])
def test_a_malformed_remap_rule_is_refused(rule: str) -> None:
    with pytest.raises(VsrInputError, match=rf"bad remap '{rule}' \(not /FROM:=/TO\)"):
        parse_remap([rule])


def test_two_rules_for_a_topic_or_two_topics_on_a_name_are_refused() -> None:
    with pytest.raises(VsrInputError, match="a second rule for the same topic"):
        parse_remap(["/vsr/state:=/a", "/vsr/state:=/b"])
    with pytest.raises(VsrInputError, match="/vsr/state and /vsr/centre would both be played on"):
        _remapped(MESSAGES, {"/vsr/state": "/x", "/vsr/centre": "/x"})
    with pytest.raises(VsrInputError, match="would both be played on /vsr/centre"):
        _remapped(MESSAGES, {"/vsr/state": "/vsr/centre"})
