"""formulations.memo: the one bounded memo formulations and palmopt keep their answers in."""

from __future__ import annotations

import gc

from formulations.memo import MISSING, Memo


def test_the_least_recently_used_answer_goes_first_and_none_is_an_answer():
    memo = Memo(2)
    memo.put("a", None)
    memo.put("b", 2)
    assert memo.get("a") is None            # a hit: now the most recently used
    memo.put("c", 3)
    assert memo.get("b") is MISSING and memo.get("a") is None and memo.get("c") == 3
    assert memo.get("a", refresh=False) is None
    memo.put("d", 4)                        # "a" was not refreshed by the last look: it goes
    assert memo.get("a") is MISSING and len(memo) == 2 and memo.get("d") == 4


def test_an_identity_key_answers_only_for_its_living_owner():
    memo = Memo(8)

    class Owner:
        pass

    first = Owner()
    key = id(first)
    memo.put(key, "first's", first)
    del first
    gc.collect()
    assert memo.get(key, None) is MISSING   # the owner is kept alive with its answer ...
    other = Owner()                         # ... so no new object can take its id and its answer
    assert id(other) != key and memo.get(id(other), other) is MISSING
    calls = []
    assert memo.lookup(id(other), lambda: calls.append(1) or "other's", other) == "other's"
    assert memo.lookup(id(other), lambda: calls.append(1) or "again", other) == "other's" and calls == [1]


def test_a_memo_of_size_zero_keeps_nothing():
    memo = Memo(0)
    memo.put("a", 1)
    assert memo.get("a") is MISSING and len(memo) == 0
