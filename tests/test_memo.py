"""Results found by identity: computed once per object, never shared between objects."""

from __future__ import annotations

from nlverify.memo import ByIdentity


class Thing:
    def __init__(self, value: int) -> None:
        self.value = value


def test_computed_once_per_object_and_never_shared() -> None:
    calls: list[int] = []

    @ByIdentity
    def square(thing: Thing) -> int:
        calls.append(thing.value)
        return thing.value ** 2

    a, b = Thing(3), Thing(3)  # equal contents, distinct objects
    assert (square(a), square(a), square(b)) == (9, 9, 9)
    assert calls == [3, 3]
    assert square.__doc__ == square.__wrapped__.__doc__  # type: ignore[attr-defined]


def test_oldest_entry_dropped_beyond_the_limit() -> None:
    calls: list[int] = []
    twice = ByIdentity(lambda t: calls.append(t.value) or 2 * t.value, limit=2)
    things = [Thing(k) for k in range(3)]
    assert [twice(t) for t in things] == [0, 2, 4]
    assert twice(things[2]) == 4 and calls == [0, 1, 2]  # still held
    assert twice(things[0]) == 0 and calls == [0, 1, 2, 0]  # dropped, recomputed
