"""Griffe extension: the API reference shows ``run_system`` and ``simulate_system`` with their real signature.

Both are written ``def run_system(spec: SystemSpec)`` under ``@_takes_spec(SystemSpec)``, which gives
the function the dataclass's signature at run time (``__signature__``: ``fmus, connections, ...``).
griffe reads the source, not the running function: it rendered ``run_system(spec)`` and warned that
each documented parameter "does not appear in the function signature". This extension gives every
function decorated ``@_takes_spec(Name)`` the parameters of the ``__init__`` that griffe's dataclasses
extension made for ``Name`` (so it is listed after ``dataclasses`` in ``mkdocs.yml``), and the
``Parameters`` section of ``Name``'s docstring, as the decorator gives the running function's
``__doc__`` (``with_parameters``: the fields are documented once, in the spec's docstring).
"""
from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import griffe

from ballscrew_cosim.cosim.fmi.simulate import with_parameters

DECORATOR = re.compile(r"_takes_spec\((\w+)\)$")


def _functions(obj: griffe.Object) -> Iterator[griffe.Function]:
    for member in obj.members.values():
        if member.is_alias:
            continue
        if isinstance(member, griffe.Function):
            yield member
        elif isinstance(member, (griffe.Module, griffe.Class)):
            yield from _functions(member)


class SpecSignature(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for func in _functions(pkg):
            for decorator in func.decorators:
                match = DECORATOR.match(str(decorator.value))
                if match and func.parent is not None and match.group(1) in func.parent.members:
                    spec = func.parent.members[match.group(1)]
                    init = spec.all_members["__init__"]
                    func.parameters = griffe.Parameters(*(p for p in init.parameters if p.name != "self"))
                    if func.docstring is not None and spec.docstring is not None:
                        func.docstring.value = with_parameters(func.docstring.value, spec.docstring.value)
