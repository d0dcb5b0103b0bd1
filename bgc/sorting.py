"""Tarjan's strongly connected components, iteratively (large models exceed Python's recursion)."""

from __future__ import annotations

__all__ = ["strongly_connected_components"]


def strongly_connected_components(graph: list[list[int]]) -> list[list[int]]:
    """SCCs of ``graph`` (node -> nodes it depends on), dependencies first.

    Tarjan's algorithm emits a component only after every component it reaches, so when edges
    point from a quantity to the quantities it is computed from, the output is an evaluation order.
    """
    index: list[int | None] = [None] * len(graph)
    low = [0] * len(graph)
    on_stack = [False] * len(graph)
    stack: list[int] = []
    result: list[list[int]] = []
    counter = 0
    for root in range(len(graph)):
        if index[root] is not None:
            continue
        work = [(root, 0)]
        while work:
            node, child = work.pop()
            if child == 0:
                index[node] = low[node] = counter
                counter += 1
                stack.append(node)
                on_stack[node] = True
            recurse = False
            for k in range(child, len(graph[node])):
                nxt = graph[node][k]
                if index[nxt] is None:
                    work.append((node, k + 1))
                    work.append((nxt, 0))
                    recurse = True
                    break
                if on_stack[nxt]:
                    low[node] = min(low[node], index[nxt])
            if recurse:
                continue
            if low[node] == index[node]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    component.append(w)
                    if w == node:
                        break
                result.append(component[::-1])
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
    return result
