import pytest

from motion4d._registry import Registry
from motion4d._validate import check_choice, check_int


def _reg():
    reg = Registry("widget method")
    reg.register("alpha", lambda: 1, summary="first")

    @reg.register("beta", summary="second", default=True, needs="video")
    def beta():
        return 2

    reg.register("gamma", lambda: 3, summary="third")
    return reg


def test_default_first_then_registration_order():
    reg = _reg()
    assert reg.default == "beta"
    assert reg.names() == ["beta", "alpha", "gamma"]
    assert list(reg) == reg.names()
    assert reg.get().function() == 2
    assert reg["gamma"]() == 3
    assert reg["beta"].meta["needs"] == "video"
    assert reg.summaries()[0] == ("beta", "second")


def test_unknown_name_suggests_closest():
    msg = r"unknown widget method 'gama' \(did you mean 'gamma'\?\)"
    with pytest.raises(ValueError, match=msg):
        _reg().get("gama")
    with pytest.raises(ValueError, match=r"choose one of: beta, alpha, gamma$"):
        _reg()["zzz"]


def test_duplicates_refused():
    reg = _reg()
    with pytest.raises(ValueError, match="already registered"):
        reg.register("alpha", lambda: 0, summary="again")
    with pytest.raises(ValueError, match="default is already 'beta'"):
        reg.register("delta", lambda: 0, summary="x", default=True)


def test_empty_registry_has_no_default():
    with pytest.raises(ValueError, match="no thing is registered"):
        _ = Registry("thing").default


def test_check_choice_and_int():
    assert check_choice("a", ["a", "b"], "mode") == "a"
    with pytest.raises(ValueError, match=r"unknown mode 'c'; choose one of: a, b"):
        check_choice("c", ["a", "b"], "mode")
    assert check_int(3.0, "n") == 3
    with pytest.raises(TypeError, match=r"n must be an integer; got 2\.5"):
        check_int(2.5, "n")
    with pytest.raises(TypeError, match="must be an integer"):
        check_int(True, "n")
    with pytest.raises(ValueError, match="n must be >= 1; got 0"):
        check_int(0, "n", minimum=1)
