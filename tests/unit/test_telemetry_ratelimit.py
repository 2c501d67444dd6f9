"""The status queryable's token bucket: never more than the rate allows, and the rate when pressed."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.telemetry.queries import TokenBucket


def test_a_flood_gets_the_burst_then_the_rate():
    bucket = TokenBucket(rate_hz=20.0, burst=10, now_s=0.0)
    # 100k queries over 10 s (10 kHz): the burst, then 20 a second.
    granted = sum(bucket.take(k * 1e-4) for k in range(100_000))
    assert 10 + 20 * 10 - 2 <= granted <= 10 + 20 * 10 + 1


def test_quiet_spells_do_not_bank_more_than_the_burst():
    bucket = TokenBucket(rate_hz=5.0, burst=3, now_s=0.0)
    assert sum(bucket.take(3600.0) for _ in range(10)) == 3  # an hour idle: still 3 at once


def test_time_going_backwards_grants_nothing_extra():
    bucket = TokenBucket(rate_hz=10.0, burst=1, now_s=100.0)
    assert bucket.take(100.0)
    assert not any(bucket.take(t) for t in (50.0, 0.0, -1e9, 100.0))
    assert bucket.take(100.1 + 1e-9)


@pytest.mark.parametrize("rate, burst", [(0.0, 1), (-1.0, 1), (float("nan"), 1), (1.0, 0)])
def test_a_bucket_that_could_never_grant_is_refused(rate, burst):
    with pytest.raises(ValueError):
        TokenBucket(rate, burst)


@given(
    rate=st.floats(0.1, 1000.0),
    burst=st.integers(1, 50),
    steps=st.lists(st.floats(0.0, 2.0), min_size=1, max_size=300),
)
def test_grants_never_exceed_burst_plus_rate_times_elapsed(rate, burst, steps):
    bucket, t, granted = TokenBucket(rate, burst, 0.0), 0.0, 0
    for dt in steps:
        t += dt
        granted += bucket.take(t)
        assert granted <= burst + rate * t + 1e-6
