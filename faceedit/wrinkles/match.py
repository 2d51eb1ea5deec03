"""Matching a face's wrinkle patches against the table (Hong et al. 2020, Eq. 5 and Eq. 6).

No Qt.  Distances between feature vectors are Euclidean divided by sqrt(D) (the RMS difference
of the log energies, so regions with different bank sizes are comparable).

- Eq. 5, :func:`match_regions`: per region m, the included row of the expression nearest to the
  face's feature vector f_m: ``argmin_i d(f_m, F_m[i])``.
- Eq. 6, :func:`match_person`: one person for all five regions, ``argmin_p sum_m lambda_m
  d(f_m, F_m[p])`` over the people who have an included row in every region for the expression;
  ``LAMBDA`` (the default weights, summing to 1) puts more on the nasolabial folds, where
  expressions change the skin most, and the least on the glabella (hair and brows often cover it).
  Weights given are normalized to sum 1.
Excluded rows never match.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from faceedit.wrinkles.regions import REGIONS

LAMBDA = {"eye_corner_left": 0.175, "eye_corner_right": 0.175, "glabella": 0.15,
          "nasolabial_left": 0.25, "nasolabial_right": 0.25}


@dataclass
class RegionMatch:
    """Eq. 5 for one region: ``row`` id (-1 when the table has no row), ``distance``, ``person``."""

    region: str
    row: int
    distance: float
    person: str = ""


@dataclass
class PersonMatch:
    """Eq. 6: ``person`` ("" when nobody has all regions), ``distance`` (the weighted sum),
    ``rows`` {region: row id}, ``region_distances`` {region: d}, ``weights`` used."""

    expression: str
    person: str
    distance: float
    rows: dict[str, int] = field(default_factory=dict)
    region_distances: dict[str, float] = field(default_factory=dict)
    weights: dict[str, float] = field(default_factory=dict)


def normalise_weights(weights: dict[str, float] | None) -> dict[str, float]:
    """``weights`` (default ``LAMBDA``) over REGIONS, non-negative, summing to 1."""
    w = dict(LAMBDA if weights is None else weights)
    bad = set(w) - set(REGIONS)
    if bad:
        raise ValueError(f"unknown wrinkle regions {', '.join(sorted(bad))} (regions: {', '.join(REGIONS)})")
    v = np.array([float(w.get(r, 0.0)) for r in REGIONS])
    if (v < 0).any() or not np.isfinite(v).all() or v.sum() <= 0:
        raise ValueError("wrinkle region weights must be >= 0 and not all 0")
    v = v / v.sum()
    return dict(zip(REGIONS, v.tolist()))


def distances(f: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(D,) vs (n,D) -> (n,) float64 RMS distances."""
    F = np.asarray(F, np.float32)
    if F.shape[0] == 0:
        return np.zeros(0)
    d = F - np.asarray(f, np.float32)[None, :]
    return np.sqrt(np.einsum("ij,ij->i", d, d, dtype=np.float64) / max(F.shape[1], 1))


class FeatureIndex:
    """The included rows' features of one expression, read once from a table: ``ids[region]``
    (n,) int64, ``F[region]`` (n,D) float32, ``person_of`` {row id: person}."""

    def __init__(self, table, expression: str):
        self.expression = expression
        self.ids: dict[str, np.ndarray] = {}
        self.F: dict[str, np.ndarray] = {}
        persons = {r.id: r.person for r in table.rows(expression=expression, included=True)}
        self.person_of = persons
        for region in REGIONS:
            ids, F = table.features(region, expression, included_only=True)
            self.ids[region], self.F[region] = ids, F
        self._persons_cache: dict[str, np.ndarray] = {}

    @classmethod
    def from_arrays(cls, expression: str, ids: dict, F: dict, person_of: dict) -> FeatureIndex:
        self = cls.__new__(cls)
        self.expression, self.ids, self.F, self.person_of = expression, ids, F, person_of
        self._persons_cache = {}
        return self

    def codes(self, region: str) -> tuple[np.ndarray, list[str]]:
        """(n,) int person code of each row of ``region`` and the code -> person list (all regions
        share the codes)."""
        if "_names" not in self._persons_cache:
            names = sorted(set(self.person_of.values()))
            self._persons_cache["_names"] = names
            self._persons_cache["_lookup"] = {p: i for i, p in enumerate(names)}
        key = "codes:" + region
        c = self._persons_cache.get(key)
        if c is None:
            look = self._persons_cache["_lookup"]
            c = self._persons_cache[key] = np.array([look[self.person_of[int(i)]] for i in self.ids[region]], np.int64)
        return c, self._persons_cache["_names"]


def match_regions(index: FeatureIndex, features: dict[str, np.ndarray]) -> dict[str, RegionMatch]:
    """Eq. 5: per region of ``features`` {region: (D,)} the nearest included row."""
    out = {}
    for region, f in features.items():
        ids, F = index.ids.get(region), index.F.get(region)
        if ids is None or ids.size == 0:
            out[region] = RegionMatch(region, -1, float("inf"))
            continue
        d = distances(f, F)
        k = int(np.argmin(d))
        out[region] = RegionMatch(region, int(ids[k]), float(d[k]), index.person_of.get(int(ids[k]), ""))
    return out


def match_person(index: FeatureIndex, features: dict[str, np.ndarray], weights: dict[str, float] | None = None,
                 exclude_person: str | None = None) -> PersonMatch:
    """Eq. 6: the person whose rows (one per region) minimise the lambda-weighted sum of the
    region distances.  A person with several rows in a region counts with their nearest one.
    ``exclude_person``: leave that person's rows out (leave-one-out evaluation)."""
    found = match_persons(index, features, weights, exclude_person, k=1)
    return found[0] if found else PersonMatch(index.expression, "", float("inf"), weights=normalise_weights(weights))


def match_persons(index: FeatureIndex, features: dict[str, np.ndarray], weights: dict[str, float] | None = None,
                  exclude_person: str | None = None, k: int = 1) -> list[PersonMatch]:
    """Eq. 6's ``k`` best people, nearest first (fewer when fewer have every weighted region)."""
    w = normalise_weights(weights)
    regions = [r for r in REGIONS if w[r] > 0]
    total = None
    nearest: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    names: list[str] = []
    for region in regions:
        ids, F = index.ids.get(region), index.F.get(region)
        if ids is None or ids.size == 0 or region not in features:
            return []
        codes, names = index.codes(region)
        d = distances(features[region], F)
        best = np.full(len(names), np.inf)
        np.minimum.at(best, codes, d)       # each person's nearest row in this region
        arg = np.full(len(names), -1, np.int64)
        hit = d == best[codes]
        arg[codes[hit]] = ids[hit]
        nearest[region] = (best, arg)
        total = w[region] * best if total is None else total + w[region] * best
    if total is None:
        return []
    if exclude_person is not None and exclude_person in names:
        total[names.index(exclude_person)] = np.inf
    out = []
    for j in np.argsort(total, kind="stable")[:max(1, int(k))]:
        if not np.isfinite(total[j]):
            break
        out.append(PersonMatch(index.expression, names[j], float(total[j]),
                               {r: int(nearest[r][1][j]) for r in regions},
                               {r: float(nearest[r][0][j]) for r in regions}, w))
    return out


def match_table(table, features: dict[str, np.ndarray], expressions=None, weights: dict[str, float] | None = None,
                exclude_person: str | None = None) -> dict[str, tuple[dict[str, RegionMatch], PersonMatch]]:
    """Eq. 5 and Eq. 6 of ``features`` {region: (D,)} over each of ``expressions`` (default every
    expression of the table) -> {expression: ({region: RegionMatch}, PersonMatch)}."""
    out = {}
    for e in (expressions or table.expressions()):
        index = FeatureIndex(table, e)
        if exclude_person is not None:
            keep = {i: p for i, p in index.person_of.items() if p != exclude_person}
            mask = {r: np.array([int(i) in keep for i in index.ids[r]], bool) for r in REGIONS}
            index = FeatureIndex.from_arrays(e, {r: index.ids[r][mask[r]] for r in REGIONS},
                                             {r: index.F[r][mask[r]] if mask[r].size else index.F[r] for r in REGIONS},
                                             keep)
        out[e] = (match_regions(index, features), match_person(index, features, weights))
    return out


def parse_weights(text: str) -> dict[str, float]:
    """``"nasolabial_left=0.3,glabella=0.1,..."`` -> {region: weight} (regions not named: 0)."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, val = part.partition("=")
        if not sep:
            raise ValueError(f"{part!r}: write REGION=WEIGHT (regions: {', '.join(REGIONS)})")
        try:
            out[name.strip()] = float(val)
        except ValueError:
            raise ValueError(f"{part!r}: the weight must be a number") from None
    return normalise_weights(out)


__all__ = ["match_persons", "match_table", "parse_weights", "LAMBDA", "FeatureIndex", "PersonMatch", "RegionMatch", "distances", "match_person", "match_regions",
           "normalise_weights"]
