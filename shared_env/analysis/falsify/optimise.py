"""Optimisers of the falsifier on the unit cube: CMA-ES and the cross-entropy method."""

from __future__ import annotations

import math
import warnings

import numpy as np

METHODS = ("cma", "cem")


def reflect_into_unit_cube(points: np.ndarray) -> np.ndarray:
    """Fold points into [0, 1] by reflection at the faces (a triangle wave of period 2)."""
    folded = np.mod(points, 2.0)
    return np.where(folded > 1.0, 2.0 - folded, folded)


class CMASearch:
    """CMA-ES (``cma``) on the unit cube, restarted when it stops.

    The strategy samples in R^d; each sample is evaluated at its reflection into [0, 1]^d and
    told with that value, so the search is unconstrained and every candidate is feasible.
    """

    def __init__(self, dimension: int, population: int, rng: np.random.Generator) -> None:
        self.dimension = dimension
        self.population = population
        self.rng = rng
        self._start()

    def _start(self) -> None:
        import cma

        x0 = self.rng.uniform(0.0, 1.0, self.dimension)
        rng = self.rng
        options = {
            "popsize": self.population,
            # Normal samples from this search's generator: seeded, and numpy's global state is
            # left alone.
            "randn": lambda *shape: rng.standard_normal(shape),
            "seed": math.nan,
            "verbose": -9,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(x0, 0.3, options)

    def ask(self) -> np.ndarray:
        if self.es.stop():
            self._start()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.points = self.es.ask()
        return reflect_into_unit_cube(np.asarray(self.points, dtype=np.float64))

    def tell(self, values: np.ndarray) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es.tell(self.points, [float(v) for v in values])


class CEMSearch:
    """Cross-entropy method on the unit cube: a diagonal Gaussian refit to the elite each
    generation (smoothed), the first generation uniform; restarted when it has collapsed."""

    ELITE = 0.1
    SMOOTHING = 0.7
    MIN_STD = 1e-3

    def __init__(self, dimension: int, population: int, rng: np.random.Generator) -> None:
        self.dimension = dimension
        self.population = population
        self.rng = rng
        self.mean: np.ndarray | None = None
        self.std = np.full(dimension, 0.3)

    def ask(self) -> np.ndarray:
        if self.mean is None or self.std.max() < self.MIN_STD:
            self.mean = None
            self.points = self.rng.uniform(0.0, 1.0, (self.population, self.dimension))
        else:
            noise = self.rng.standard_normal((self.population, self.dimension))
            self.points = np.clip(self.mean + self.std * noise, 0.0, 1.0)
        return self.points

    def tell(self, values: np.ndarray) -> None:
        n_elite = max(2, int(math.ceil(self.ELITE * len(values))))
        elite = self.points[np.argsort(values, kind="stable")[:n_elite]]
        mean, std = elite.mean(axis=0), elite.std(axis=0)
        if self.mean is None:
            self.mean, self.std = mean, np.maximum(std, 0.05)
            return
        a = self.SMOOTHING
        self.mean = a * mean + (1 - a) * self.mean
        self.std = a * std + (1 - a) * self.std


OPTIMISERS = {"cma": CMASearch, "cem": CEMSearch}
