"""core.registry: the one look-up rule (collisions, did-you-mean, lazy targets, entry points)."""

from __future__ import annotations

import importlib.metadata
import sys
import types

import pytest

from svrbench.bench.core.errors import InputError
from svrbench.bench.core.registry import Registry, suggest


def test_suggest_near_or_known():
    assert suggest("elipsoid", ["ellipsoid", "oracle"]) == "; did you mean 'ellipsoid'?"
    assert suggest("zzzz", ["b", "a"]) == "; known: a, b"
    assert suggest("x", ["root"], "options") == "; known options: root"
    assert suggest("x", []) == "; known: (none)"


def test_get_collision_and_replace():
    r = Registry("thing", {"a": "m:A"})
    assert r.get("a") == "m:A" and "a" in r and r.names() == ["a"] and len(r) == 1
    r.register("a", "m:A")  # the same value again is no collision
    with pytest.raises(InputError, match=r"thing 'a' from 'm:B' collides with the 'm:A' already registered"):
        r.register("a", "m:B")
    r.register("a", "m:B", replace=True)
    assert r.get("a") == "m:B"
    with pytest.raises(InputError, match=r"^where: unknown thing 'b'; known: a$"):
        r.get("b", "where")


def test_load_imports_only_when_asked(monkeypatch):
    mod = types.ModuleType("svr_reg_fake")
    mod.Thing = object()
    monkeypatch.setitem(sys.modules, "svr_reg_fake", mod)
    r = Registry("thing", {"t": "svr_reg_fake:Thing", "bad": "svr_reg_fake:Nope", "nomod": "svr_no_mod_xyz:A"})
    assert r.load("t") is mod.Thing
    with pytest.raises(InputError, match="has no attribute 'Nope'"):
        r.load("bad")
    with pytest.raises(InputError, match="cannot import 'svr_no_mod_xyz'"):
        r.load("nomod")


def test_entry_points_read_on_first_use_and_collide(monkeypatch):
    calls = []

    def fake_entry_points(group):
        calls.append(group)
        return [importlib.metadata.EntryPoint(name=n, value=v, group=group)
                for n, v in (("ext", "pkg:Ext"), ("a", "pkg:Other"))]

    monkeypatch.setattr(importlib.metadata, "entry_points", fake_entry_points)
    r = Registry("thing", {"b": "m:B"})
    r.add_entry_points("svr.things", lambda ep: ep.value)
    assert calls == []
    assert r.names() == ["a", "b", "ext"] and calls == ["svr.things"]
    assert r.get("ext") == "pkg:Ext" and calls == ["svr.things"]  # read once
    r2 = Registry("thing", {"a": "m:A"})
    r2.add_entry_points("svr.things", lambda ep: ep.value)
    with pytest.raises(InputError, match="'a' from 'pkg:Other' collides"):
        r2.names()
