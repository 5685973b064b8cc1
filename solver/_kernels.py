"""What the compiled kernels share: the numba types of their named groups of arguments.

A kernel takes a few named tuples (`typing.NamedTuple`) rather than a long row of arrays;
`group_type` gives each one's compiled type for the kernel's explicit signature, so that the
kernel still compiles when its module is imported (and is cached beside it).
"""

from __future__ import annotations

from numba import types

F1, F2 = types.float64[::1], types.float64[:, ::1]
C1, C2 = types.complex128[::1], types.complex128[:, ::1]
I1 = types.int64[::1]


def group_type(group: type, *members: types.Type) -> types.Type:
    """The compiled type of a group of arguments: a named tuple of `members` (numba types
    one whose members are all alike as a uniform tuple)."""
    if len(set(members)) == 1:
        return types.NamedUniTuple(members[0], len(members), group)
    return types.NamedTuple(members, group)
