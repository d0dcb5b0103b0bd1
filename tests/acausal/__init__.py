"""An independent check of bgc on random linear bond graphs.

``graph`` holds a bond graph as data and writes it as ``.bg`` text (and reads that text back);
``generate`` draws random, well-posed graphs of three families from a seed; ``reference`` is the
acausal descriptor system that serves as the truth; ``compare`` runs bgc on a graph and measures
its disagreement with the reference; ``minimise`` shrinks a failing graph to a small one that
still fails and keeps it in ``tests/regressions/``; ``blas`` keeps the small matrices of all this
on one BLAS thread.

The tests are ``tests/test_random_graphs.py``, at the generator's full sizes (5 to 60 elements).
To minimise a failing graph (from ``tests/``)::

    PYTHONPATH=..:. python -m acausal.minimise loops 3 10 scap_conflict_one_junction
"""
