"""``from_mapping``, ``check_types``, ``to_mapping``: nested mappings <-> settings dataclasses, by their annotations."""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from typing import Any, Dict, List, Literal, Optional, Tuple

import pytest

from flowdrive_planner.config_mapping import check_types, from_mapping, to_mapping
from flowdrive_planner.model import ModelConfig
from flowdrive_planner.planning import CoreConfig
from flowdrive_planner.training.config import TrainingConfig


class Colour(enum.Enum):
    RED = 1
    GREEN = 2


@dataclass(frozen=True)
class Inner:
    size: int = 1
    scale: float = 0.5
    name: Literal["a", "b"] = "a"


@dataclass(frozen=True)
class Outer:
    inner: Inner = field(default_factory=Inner)
    flag: bool = False
    limit: Optional[float] = None
    offsets: Tuple[float, ...] = (0.0,)
    pair: Tuple[int, int] = (1, 2)
    names: List[str] = field(default_factory=list)
    table: Dict[str, float] = field(default_factory=dict)
    colour: Colour = Colour.RED
    anything: Any = None
    label: str = "x"

    def __post_init__(self) -> None:
        check_types(self)


def test_nested_mappings_build_frozen_dataclasses_with_converted_values() -> None:
    built = from_mapping(
        Outer,
        {
            "inner": {"size": 3, "scale": 2, "name": "b"},
            "flag": True,
            "limit": 4,
            "offsets": [1, 2.5],
            "pair": [3, 4],
            "names": ("p", "q"),
            "table": {"k": 1},
            "colour": "GREEN",
            "anything": [object],
        },
    )
    assert built.inner == Inner(3, 2.0, "b") and isinstance(built.inner.scale, float)
    assert (built.flag, built.limit, built.offsets, built.pair) == (True, 4.0, (1.0, 2.5), (3, 4))
    assert isinstance(built.limit, float) and all(isinstance(v, float) for v in built.offsets)
    assert (built.names, built.table, built.colour, built.anything) == (["p", "q"], {"k": 1.0}, Colour.GREEN, [object])
    assert from_mapping(Outer, {}) == Outer()
    assert from_mapping(Outer, {"inner": None}) == Outer()  # an empty YAML node: the defaults
    assert from_mapping(Outer, {"colour": 2}).colour is Colour.GREEN  # an enum by value too
    assert from_mapping(Outer, {"limit": None}).limit is None


@dataclass(frozen=True)
class Middle:
    inner: Inner = field(default_factory=lambda: Inner(size=7, name="b"))  # not Inner's own defaults


@dataclass(frozen=True)
class Top:
    middle: Middle = field(default_factory=lambda: Middle(Inner(size=9, scale=4.0)))
    spare: Optional[Inner] = None


def test_a_partial_nested_mapping_fills_in_the_enclosing_fields_default() -> None:
    assert from_mapping(Middle, {"inner": {"scale": 2.0}}).inner == Inner(7, 2.0, "b")
    assert from_mapping(Middle, {"inner": None}) == Middle()  # an empty node: the field's default
    assert from_mapping(Top, {"middle": {"inner": {"name": "b"}}}).middle.inner == Inner(9, 4.0, "b")  # two levels
    assert from_mapping(Top, {"middle": {}}) == Top()
    assert from_mapping(Top, {"spare": None}).spare is None  # an optional dataclass keeps its None
    assert from_mapping(Top, {"spare": {"size": 2}}).spare == Inner(2, 0.5, "a")  # no dataclass default: Inner's
    with pytest.raises(ValueError, match=r"Middle.inner: unknown keys \['sise'\]"):
        from_mapping(Middle, {"inner": {"sise": 2}})


def test_to_mapping_is_the_inverse() -> None:
    value = Outer(Inner(2, 1.5, "b"), True, 3.0, (1.0, 2.0), (5, 6), ["n"], {"t": 0.5}, Colour.GREEN, None, "y")
    plain = to_mapping(value)
    assert (
        plain["offsets"] == [1.0, 2.0]
        and plain["colour"] == "GREEN"
        and plain["inner"]
        == {
            "size": 2,
            "scale": 1.5,
            "name": "b",
        }
    )
    assert from_mapping(Outer, plain) == value
    for config in (CoreConfig(), TrainingConfig(), ModelConfig(hidden_dim=96, num_heads=4)):
        assert from_mapping(type(config), to_mapping(config)) == config
        assert to_mapping(config) == _lists(dataclasses.asdict(config))  # the same plain layout as before


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _lists(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_lists(item) for item in value]
    return value


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"bogus": 1}, r"^Outer: unknown keys \['bogus'\]; expected a subset of \['anything', 'colour', "),
        (
            {"inner": {"sise": 1}},
            r"^Outer\.inner: unknown keys \['sise'\]; expected a subset of \['name', 'scale', 'size'\]$",
        ),
        ({"inner": {"size": 2.5}}, r"^Outer\.inner\.size: expected an int, got 2\.5 \(float\)$"),
        ({"inner": {"size": True}}, r"^Outer\.inner\.size: expected an int, got True \(bool\)$"),
        ({"inner": {"scale": "1"}}, r"^Outer\.inner\.scale: expected a number, got '1' \(str\)$"),
        ({"inner": {"name": "c"}}, r"^Outer\.inner\.name: expected one of \['a', 'b'\], got 'c' \(str\)$"),
        ({"inner": 3}, r"^Outer\.inner: expected a mapping for Inner, got 3 \(int\)$"),
        ({"flag": 1}, r"^Outer\.flag: expected a bool, got 1 \(int\)$"),
        ({"limit": "x"}, r"^Outer\.limit: expected a number, got 'x' \(str\)$"),
        ({"offsets": [1.0, "x"]}, r"^Outer\.offsets\[1\]: expected a number, got 'x' \(str\)$"),
        ({"offsets": "12"}, r"^Outer\.offsets: expected Tuple\[float, \.\.\.\], got '12' \(str\)$"),
        ({"pair": [1]}, r"^Outer\.pair: expected 2 values \(Tuple\[int, int\]\), got 1$"),
        ({"table": {"k": "v"}}, r"^Outer\.table\['k'\]: expected a number, got 'v' \(str\)$"),
        ({"colour": "BLUE"}, r"^Outer\.colour: expected one of \['RED', 'GREEN'\] \(Colour\), got 'BLUE' \(str\)$"),
        ({"limit": "${..x}"}, r"got '\$\{\.\.x\}' \(str\); an unresolved interpolation: convert with OmegaConf"),
        ({"label": 3}, r"^Outer\.label: expected a str, got 3 \(int\)$"),
    ],
)
def test_errors_name_the_dotted_path_the_expected_and_the_received(values: Dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        from_mapping(Outer, values)


def test_check_types_converts_and_checks_direct_construction() -> None:
    built = Outer(inner={"size": 2}, offsets=[1, 2], limit=1)  # type: ignore[arg-type]
    assert built.inner == Inner(size=2) and built.offsets == (1.0, 2.0) and built.limit == 1.0
    with pytest.raises(ValueError, match=r"^Outer\.flag: expected a bool, got 'yes' \(str\)$"):
        Outer(flag="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^Outer\.inner\.size: expected an int"):  # a nested mapping keeps the path
        Outer(inner={"size": "2"})  # type: ignore[arg-type]


def test_omegaconf_nodes_are_read_as_mappings_and_sequences() -> None:
    from omegaconf import OmegaConf

    node = OmegaConf.create({"inner": {"size": 4}, "offsets": [1, 2]})  # a DictConfig holding a ListConfig
    built = from_mapping(Outer, node)
    assert built.inner == Inner(size=4) and built.offsets == (1.0, 2.0)


def test_only_dataclasses_and_mappings_are_accepted() -> None:
    with pytest.raises(TypeError, match="expected a dataclass type"):
        from_mapping(dict, {})  # type: ignore[type-var]
    with pytest.raises(ValueError, match=r"^Outer: expected a mapping, got \[\] \(list\)$"):
        from_mapping(Outer, [])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="expected a dataclass instance"):
        to_mapping(Outer)
