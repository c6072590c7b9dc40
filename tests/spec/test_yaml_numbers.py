"""YAML 1.2 floats: ``1e-9`` is a number in a spec (PyYAML alone reads it as a string)."""

from vkctask.spec.source import compose


def test_exponent_without_a_dot_is_a_float() -> None:
    data, _, issues = compose("a: 1e-9\nb: 2E3\nc: -3e+2\nd: 7\ne: 1e\nf: '1e-9'\n", "x.yaml")
    assert not issues
    assert data == {"a": 1e-9, "b": 2000.0, "c": -300.0, "d": 7, "e": "1e", "f": "1e-9"}
