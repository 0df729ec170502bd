"""The compiled PCG64 against numpy's own generator."""

import numba
import numpy as np
import pytest

from intermittent_env.utils.pcg64 import next_double, state_words


@numba.njit
def _doubles(words: np.ndarray, n: int) -> np.ndarray:
    high, low, inc_high, inc_low = words[0], words[1], words[2], words[3]
    out = np.empty(n)
    for k in range(n):
        high, low, out[k] = next_double(high, low, inc_high, inc_low)
    words[0], words[1] = high, low
    return out


@pytest.mark.parametrize("seed", [0, 1, 7, 12345, 2**40 + 3, 2**127 + 11, None])
def test_compiled_pcg64_gives_numpys_doubles(seed):
    """The same values as ``Generator(PCG64(seed)).random()``, bit for bit, and the same
    state afterwards (so a stream can go on in numpy or here)."""
    bits = np.random.PCG64(seed)
    words = state_words(bits)
    reference = np.random.Generator(bits)
    for n in (1, 1000, 200_000):
        np.testing.assert_array_equal(_doubles(words, n), reference.random(n))
        np.testing.assert_array_equal(words, state_words(bits))


def test_state_words_split_the_128_bit_state():
    bits = np.random.PCG64(5)
    state = bits.state["state"]
    high, low, inc_high, inc_low = (int(w) for w in state_words(bits))
    assert (high << 64) | low == state["state"] and (inc_high << 64) | inc_low == state["inc"]
