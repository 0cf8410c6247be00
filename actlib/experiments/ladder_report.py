"""Reading the stored diagnosis ladder (:mod:`actlib.experiments.ladder`): table rows and verdicts.

Nothing here trains or recomputes: every number comes from ``data/results/ch3_ladder_*.json``
(a rung that is not stored, or was stored with another configuration, reads as not yet run).

Verdict rules, stated once so that every sentence of the chapter follows them:

* ACF *beats* a baseline on a rung when every ACF seed's mean diagonal R² is above every baseline
  seed's, *loses* when every one is below, and *ties* otherwise (the seed ranges overlap). With a
  single seed on either side there is no spread: the verdict is only *above* or *below*, and
  never counts as beating.
* A change's *effect* is the difference of ACF's mean diagonal (mean over the seeds both runs
  have) between a variant and its reference, at the same budget: for rung (d), the reference protocol against
  ours; for rung (a), our data through the mixing against our pixels (and the reference protocol
  through the mixing against ours); for rungs (b), (c), (e), the variant against rung (d) on our
  protocol; for rung (g), Markov's diagonal against Markov's of rung (d) on our protocol. It is
  *clear* when the two seed ranges do not overlap.
* A factor is *recovered* in a run when its aligned R² (the diagonal entry after Hungarian
  alignment) is above :data:`RECOVERED_R2` in every seed.
* The *gap* of a domain is the thesis's ACF mean diagonal (Table 3.2) minus ours on pixels at the
  quick budget (rung d, our protocol); a change's share of the gap is effect / gap.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from actlib.experiments import ladder as _ladder
from actlib.experiments.thesis_numbers import TABLE_3_2

__all__ = ["stored_cells", "load_ladder", "diag_seeds", "compare", "effect", "ladder_rows", "statistics_rows",
           "markov_verdict", "cnn_verdict", "acf_variant_verdict", "protocol_verdict", "ceiling_verdict",
           "tuned_diag_by_seed", "tuned_variant_verdict", "verdicts"]

Records = Mapping[str, dict[str, Any] | None]


def stored_cells() -> str:
    """What the stored Table 3.2 cells say on Taxi and DoorKey: the quick ACF cell and the full
    Markov cell (each only when stored with its current configuration) against the thesis's ACF."""
    from actlib.experiments.factorization import make_cell
    from actlib.results import ResultIntegrityError, load_result

    def diag(domain: str, method: str, mode: str, suffix: str) -> float | None:
        cell = make_cell(domain, method, mode=mode)
        try:
            record = load_result(cell.name + suffix)
        except (FileNotFoundError, ResultIntegrityError):
            return None
        current = record["config"].get("config_hash") == cell.config_hash
        return float(record["values"]["summary"]["diag"][0]) if current else None

    said = []
    for domain in ("taxi", "doorkey"):
        acf, markov = diag(domain, "acf", "quick", "_quick"), diag(domain, "markov", "full", "")
        thesis = TABLE_3_2["acf"][domain]["diag"][0]
        if acf is None or markov is None:
            said.append(f"on {domain} the stored cells are not both current")
            continue
        said.append(f"on {domain} the stored quick ACF cell reaches a diag of {acf:.3f} (thesis {thesis:.3f}), "
                    f"{'above' if acf > markov else 'not above'} the stored full Markov cell's {markov:.3f}")
    return "; ".join(said)


#: Rung (e)'s variants (latent noise and λ weights) and what each changes, as the verdicts say it.
RUNG_E_CHANGES = {"noise0": "with no latent noise (σ = 0 in line 3)", "noise02": "with latent noise σ = 0.2",
                  "align5": "with λ_align = 5"}
#: Aligned R² above which a factor counts as recovered: its latent explains most of its variance.
RECOVERED_R2 = 0.5
#: Seed sets a rung may be stored with, in order of preference (two seeds, else one).
SEED_SETS = ((0, 1), (0,))


def load_ladder(seed_sets=SEED_SETS) -> dict[str, dict[str, Any] | None]:
    """Every defined rung's stored record (:func:`ladder.stored_result`) for the first seed set of
    ``seed_sets`` it is stored with, or None, by name."""
    out: dict[str, dict[str, Any] | None] = {}
    for seeds in seed_sets:
        for name, rung in _ladder.ladder(seeds).items():
            if out.get(name) is None:
                out[name] = _ladder.stored_result(rung)
    return out


def diag_by_seed(records: Records, name: str | None, method: str = "acf") -> dict[int, float] | None:
    """Seed -> mean diagonal R² of ``method`` in the stored rung ``name`` (None if absent)."""
    record = records.get(name) if name else None
    if record is None or method not in record["values"]["methods"]:
        return None
    return {int(row["seed"]): float(row["diag"]) for row in record["values"]["methods"][method]["per_seed"]}


def diag_seeds(records: Records, name: str | None, method: str = "acf") -> list[float] | None:
    """Per-seed mean diagonal R² of ``method`` in the stored rung ``name`` (None if absent)."""
    by_seed = diag_by_seed(records, name, method)
    return None if by_seed is None else list(by_seed.values())


#: Seeds each side needs before a seed spread exists to compare.
MIN_SEEDS_FOR_SPREAD = 2


def compare(a: list[float], b: list[float]) -> str:
    """``"beats"``, ``"loses"`` or ``"ties"``: whether every value of ``a`` is above (below) every
    value of ``b``; with fewer than :data:`MIN_SEEDS_FOR_SPREAD` values on a side, ``"above"`` or
    ``"below"`` by the means (see the module docstring)."""
    if not a or not b:
        raise ValueError("compare needs at least one value on each side")
    if min(len(a), len(b)) < MIN_SEEDS_FOR_SPREAD:
        return "above" if np.mean(a) > np.mean(b) else "below"
    if min(a) > max(b):
        return "beats"
    if max(a) < min(b):
        return "loses"
    return "ties"


def effect(variant: Mapping[int, float], reference: Mapping[int, float]) -> tuple[float, bool, int] | None:
    """(mean(variant) − mean(reference) over their common seeds, whether those seed ranges are
    disjoint, never with a single common seed; the number of common seeds); None without a
    common seed. Arguments map seed -> diag."""
    common = sorted(set(variant) & set(reference))
    if not common:
        return None
    a, b = [variant[s] for s in common], [reference[s] for s in common]
    return float(np.mean(a) - np.mean(b)), compare(a, b) in ("beats", "loses"), len(common)


#: How the prose names each domain (the thesis's spelling).
DISPLAY_NAMES = {"grid2d": "Grid2D", "fourrooms": "FourRooms", "taxi": "Taxi", "doorkey": "DoorKey"}


def _possessive(domain: str) -> str:
    """``"Taxi's"``, ``"FourRooms'"``: the domain's display name in the possessive."""
    name = DISPLAY_NAMES.get(domain, domain)
    return name + ("'" if name.endswith("s") else "'s")


def _name(rung: str, domain: str, variant: str) -> str:
    return f"ch3_ladder_{rung}_{domain}_{variant}"


def _reference(rung: _ladder.Rung) -> str | None:
    """The result name a rung's ACF effect is measured against (module docstring)."""
    if rung.rung == "d":
        return None if rung.protocol == "ours" else _name("d", rung.domain, "ours")
    if rung.rung == "a":
        return _name("d", rung.domain, "ours") if rung.protocol == "ours" else _name("a", rung.domain, "ours")
    return _name("d", rung.domain, "ours")


def _reference_diags(records: Records, rung: _ladder.Rung, method: str) -> dict[int, float] | None:
    """Seed -> diag of ``method`` in what ``rung`` is measured against: its tuned cell for a rung on
    a tuned pick, else the ladder rung :func:`_reference` names (None where not stored)."""
    if rung.tuned_reference:
        return tuned_diag_by_seed(rung.domain, method)
    return diag_by_seed(records, _reference(rung), method)


def ladder_rows(records: Records) -> list[dict[str, Any]]:
    """One row per defined rung variant and method: per-seed diag, mean, effect vs its reference."""
    rows = []
    for name, rung in _ladder.ladder().items():
        base = {"rung": rung.rung, "domain": rung.domain, "variant": rung.variant}
        if records.get(name) is None:
            rows.append({**base, "source": "not yet run"})
            continue
        reference = rung.tuned_reference or _reference(rung)
        for method, _ in rung.methods:
            values = diag_by_seed(records, name, method)
            row = {**base, "method": method,
                   "diag per seed": ", ".join(f"{v:.3f} (seed {s})" for s, v in values.items()),
                   "mean diag": float(np.mean(list(values.values()))),
                   "train s": records[name]["values"]["methods"][method]["train_s"],
                   "source": f"stored ladder run ({_count(len(values), 'seed')}, quick budget)"}
            ref = _reference_diags(records, rung, method)
            change = None if ref is None else effect(values, ref)
            if change is not None:
                row["reference"] = reference.removeprefix("ch3_ladder_")
                row["effect"] = change[0]
            rows.append(row)
    defined = {rung.rung for rung in _ladder.ladder().values()}
    for rung in sorted(set(_ladder.RUNG_TITLES) - defined):
        rows.append({"rung": rung, "variant": _ladder.RUNG_TITLES[rung],
                     "source": "not yet run (no variant defined in actlib.experiments.ladder)"})
    return rows


def statistics_rows(records: Records, domain: str | None = None) -> list[dict[str, Any]]:
    """``b_j`` and marginals of the training data of each stored protocol (of ``domain``, default
    all; rungs a and d collect the same data for a protocol, the first stored one is read)."""
    rows, seen = [], set()
    for name, rung in _ladder.ladder().items():
        if (rung.rung not in ("a", "d") or records.get(name) is None or (rung.domain, rung.protocol) in seen
                or domain not in (None, rung.domain)):
            continue
        seen.add((rung.domain, rung.protocol))
        data = records[name]["values"]["data"]
        row = {"domain": rung.domain, "protocol": rung.protocol}
        row.update({f"b {f}": b for f, b in zip(data["factor_names"], data["b_cell_mean"], strict=True)})
        row.update({f"P({k})": v for k, v in data["marginals"].items()})
        rows.append({**row, "source": "stored ladder run (training data)"})
    return rows


def recovered(records: Records, name: str, method: str = "acf") -> list[str] | None:
    """Factor names whose aligned R² exceeds :data:`RECOVERED_R2` in every seed of ``name``."""
    record = records.get(name)
    if record is None or method not in record["values"]["methods"]:
        return None
    diagonals = np.array([np.diag(np.asarray(row["r2_aligned"]))
                          for row in record["values"]["methods"][method]["per_seed"]])
    names = record["values"]["data"]["factor_names"]
    return [f for f, ok in zip(names, np.all(diagonals > RECOVERED_R2, axis=0), strict=True) if ok]


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _fmt(values: list[float]) -> str:
    return "/".join(f"{v:.3f}" for v in values)


#: How a sentence says each outcome of :func:`compare` ("ACF beats Markov", "ties with", ...).
_VERBS = {"beats": "beats", "loses": "loses to", "ties": "ties with", "above": "is above", "below": "is below"}


def _vs_markov(records: Records, name: str) -> str | None:
    acf, markov = diag_seeds(records, name, "acf"), diag_seeds(records, name, "markov")
    if acf is None or markov is None:
        return None
    verdict = compare(acf, markov)
    verb = _VERBS[verdict]
    spread = "; one seed, no spread" if verdict in ("above", "below") else ""
    return f"ACF {verb} Markov (diag {_fmt(acf)} against {_fmt(markov)}{spread})"


def _shift(change: tuple[float, bool, int] | None, what: str) -> str:
    if change is None:
        return f"{what} cannot be measured (no common seed)"
    if change[2] < MIN_SEEDS_FOR_SPREAD:
        return f"{what} by {change[0]:+.3f} (one seed, no spread)"
    return f"{what} by {change[0]:+.3f} ({'outside' if change[1] else 'within'} the seed spread)"


def _conclusion(records: Records, domain: str, gap: float, changes: Mapping[str, tuple[float, bool, int]]) -> str:
    """Which rung carries ``domain``'s gap. A change on pixels that closes at least half of it outside
    the seed spread does. Otherwise rung (a) decides between perception (removing it closes half of
    the gap outside the seed spread and ACF then beats Markov), both (removing it closes half of the
    gap, but ACF then neither beats Markov nor reaches the thesis) and the objective (ACF neither
    beats Markov nor reaches the thesis even without perception, which closes less than half); else
    the ladder does not say. Where
    perception is singled out, rung (h) splits it: if the encoder trained on the true factors reaches
    the thesis's score in every seed, the images and the encoder suffice and the objective's
    training of the encoder on pixels is what falls short; otherwise the images (for this encoder)
    are."""
    carrying = [name for name, (shift, clear, _) in changes.items() if clear and gap > 0 and shift >= gap / 2]
    if carrying:
        return f"on {domain}, {' and '.join(carrying)} closes at least half of the gap outside the seed spread"
    text = (f"on {domain}, none of the changes run on pixels ({len(changes)} so far) closes half of the gap "
            "outside the seed spread")
    mixed = _name("a", domain, "ours")
    acf, markov = diag_seeds(records, mixed), diag_seeds(records, mixed, "markov")
    if acf is None or markov is None:
        return text + "; rung (a) is not yet run"
    perception = effect(diag_by_seed(records, mixed), diag_by_seed(records, _name("d", domain, "ours")))
    versus = compare(acf, markov)
    closes = bool(perception and perception[1] and gap > 0 and perception[0] >= gap / 2)
    if closes and versus != "beats" and np.mean(acf) < TABLE_3_2["acf"][domain]["diag"][0]:
        verb = _VERBS[versus]
        return text + (f"; removing perception closes at least half of it ({perception[0]:+.3f}, outside the seed "
                       f"spread), but without it ACF still {verb} Markov and stays below the thesis's diag: "
                       "perception carries part of the gap and the objective, even on the true factors, the rest"
                       + _cnn_clause(records, domain))
    if closes and versus == "beats":
        text += (f", but removing perception does ({perception[0]:+.3f}, outside the seed spread), and "
                 "without it ACF beats Markov")
        probe = diag_seeds(records, _name("h", domain, _ladder.PROBE), _ladder.PROBE)
        if probe is None:
            return text + ": the gap is in perception (the pixel encoder or the images), not in the objective"
        if min(probe) >= TABLE_3_2["acf"][domain]["diag"][0]:
            return text + (f"; yet the same encoder, trained on the true factors, reads them off these pixels "
                           f"(diag {_fmt(probe)}, rung h): the images and the encoder suffice, and the gap is "
                           "in what the objective makes the encoder learn from pixels")
        return text + (f", and the same encoder trained on the true factors stays below the thesis's score "
                       f"(diag {_fmt(probe)}, rung h): the gap is in perception, the images as this encoder "
                       "sees them, not in the objective")
    if versus != "beats" and np.mean(acf) < TABLE_3_2["acf"][domain]["diag"][0]:
        return text + (", and ACF neither beats Markov nor reaches the thesis's diag even on the true factors "
                       "without perception: the shortfall lies in what the objective learns at these untuned "
                       "settings, not in the encoder of pixels")
    return text + "; rung (a) does not single out perception or the objective either"


def _cnn_clause(records: Records, domain: str) -> str:
    """Where a CNN probe (rung h) reads ``domain``'s factors at the thesis's score in every seed and
    ACF was trained with that CNN (rung b): the clause saying what is left of the perception part."""
    probe = diag_seeds(records, _name("h", domain, f"{_ladder.PROBE}_cnn"), _ladder.PROBE)
    acf = diag_seeds(records, _name("b", domain, "cnn"))
    thesis = TABLE_3_2["acf"][domain]["diag"][0]
    if probe is None or acf is None or min(probe) < thesis:
        return ""
    return (f"; a CNN reads the factors off these pixels (diag {_fmt(probe)}, rung h), yet ACF trained with that "
            f"CNN reaches {_fmt(acf)} (rung b): with an encoder that can see the factors, what remains of the "
            "gap is in what the objective makes it learn")


def markov_verdict(records: Records, domain: str) -> str:
    """Rung (g) on ``domain``: how far each Markov setting moves its quick diag, against the thesis's."""
    thesis = TABLE_3_2["markov"][domain]["diag"][0]
    reference = diag_by_seed(records, _name("d", domain, "ours"), "markov")
    if reference is None:
        return f"rung (g) on {domain} cannot be read yet (its reference, rung (d) on our protocol, is not run)"
    base = float(np.mean(list(reference.values())))
    text = (f"our untuned quick Markov on {domain} averages a diag of {base:.3f} ({_fmt(list(reference.values()))}) "
            f"against the thesis's {thesis:.3f}")
    moves = []
    for name, rung in _ladder.ladder().items():
        if rung.rung != "g" or rung.domain != domain:
            continue
        values = diag_by_seed(records, name, "markov")
        if values is None:
            moves.append(f"{rung.variant} is not yet run")
            continue
        change = effect(values, reference)
        moves.append(_shift(change, f"{rung.variant} moves it to {np.mean(list(values.values())):.3f},"))
    if not moves:
        return text
    text += "; " + "; ".join(moves)
    stored = {rung.variant: diag_by_seed(records, name, "markov") for name, rung in _ladder.ladder().items()
              if rung.rung == "g" and rung.domain == domain}
    means = {variant: float(np.mean(list(v.values()))) for variant, v in stored.items() if v}
    if means and base > thesis:
        closest = min(means, key=means.get)
        share = (base - means[closest]) / (base - thesis)
        text += (f"; {closest} goes furthest, {share:.0%} of the way to the thesis's Markov, so "
                 + ("this one change carries at least half of the difference" if share >= 0.5 else
                    "no single change of these carries half of the difference"))
    return text


def cnn_verdict(records: Records, domain: str) -> str:
    """Rung (b) on ``domain`` for ACF and Markov: each method's CNN diag against its MLP one (rung d)."""
    name, reference = _name("b", domain, "cnn"), _name("d", domain, "ours")
    versus = _vs_markov(records, name)
    if versus is None:
        return f"rung (b) on {domain} (a CNN encoder for ACF and Markov) is not yet run"
    shifts = []
    for method in ("acf", "markov"):
        values, ref = diag_by_seed(records, name, method), diag_by_seed(records, reference, method)
        label = "ACF's" if method == "acf" else "Markov's"
        shifts.append(_shift(None if ref is None else effect(values, ref),
                             f"the CNN moves {label} diag against the MLP encoder"))
    return f"with a CNN encoder on {_possessive(domain)} pixels, {versus}; " + "; ".join(shifts)


def acf_variant_verdict(records: Records, domain: str, rung: str, variant: str, change: str) -> str:
    """A rung that changes ACF only (``change`` says how, e.g. "with linear latents instead of
    tanh"), on ``domain``: its diag against ACF's of rung (d) on our data, and the effect."""
    name, reference = _name(rung, domain, variant), _name("d", domain, "ours")
    values, ref = diag_by_seed(records, name), diag_by_seed(records, reference)
    if values is None:
        return f"rung ({rung}) on {domain} {change} is not yet run"
    thesis = TABLE_3_2["acf"][domain]["diag"][0]
    text = f"{change}, ACF on {domain} reaches a diag of {_fmt(list(values.values()))}"
    if ref is None:
        return text + f" (the thesis's {thesis:.3f})"
    return (text + f" against {_fmt(list(ref.values()))} with the Table 3.2 cell's settings (the thesis's {thesis:.3f}); "
            + _shift(effect(values, ref), "the change moves ACF's diag"))


def tuned_diag_by_seed(domain: str, method: str) -> dict[int, float] | None:
    """Seed -> diag of Chapter 3's stored tuned cell of (``domain``, ``method``), if current (None otherwise)."""
    from actlib.experiments.chapter3 import TUNED_MODE, TUNED_SEEDS
    from actlib.experiments.tuning import picked_cell
    from actlib.results import lookup

    cell = picked_cell(method, domain, TUNED_SEEDS, mode=TUNED_MODE)
    found = None if cell is None else lookup(cell, "full")
    if found is None or found.status != "stored":
        return None
    return {int(row["seed"]): float(row["diag"]) for row in found.record["values"]["per_seed"]}


def tuned_variant_verdict(records: Records, domain: str, rung: str, variant: str, change: str) -> str:
    """A rung that changes one thing of Chapter 3's tuned ACF (:func:`ladder.tuned_rung`; ``change``
    says what): its diag against the stored tuned ACF on the common seeds, and against the tuned Markov."""
    name = _name(rung, domain, variant)
    values = diag_by_seed(records, name)
    if values is None:
        return f"rung ({rung}) on {domain}, the tuned ACF {change}, is not yet run"
    text = f"the tuned ACF on {domain} {change} reaches a diag of {_fmt(list(values.values()))}"
    tuned, markov = tuned_diag_by_seed(domain, "acf"), tuned_diag_by_seed(domain, "markov")
    if tuned is not None:
        common = [tuned[s] for s in sorted(set(values) & set(tuned))]
        text += f" against {_fmt(common)} as tuned; " + _shift(effect(values, tuned), "the change moves its diag")
    if markov is not None:
        verb = _VERBS[compare(list(values.values()), list(markov.values()))]
        text += f"; it {verb} the tuned Markov (diag {_fmt(list(markov.values()))})"
    return text


def protocol_verdict(records: Records, domain: str, protocol: str, change: str) -> str:
    """Rung (d) with ``protocol`` on ``domain`` (``change`` says what it changes, e.g. "with one
    fixed layout"): ACF against Markov on it, and how far it moves each method's diag against
    rung (d) on our protocol."""
    name, reference = _name("d", domain, protocol), _name("d", domain, "ours")
    versus = _vs_markov(records, name)
    if versus is None:
        return f"rung (d) on {domain} {change} is not yet run"
    shifts = []
    for method, label in (("acf", "ACF's"), ("markov", "Markov's")):
        values, ref = diag_by_seed(records, name, method), diag_by_seed(records, reference, method)
        shifts.append(_shift(None if ref is None else effect(values, ref),
                             f"the change moves {label} diag against our protocol"))
    return f"{change}, {versus}; " + "; ".join(shifts)


def ceiling_verdict(records: Records, domain: str, variant: str = _ladder.PROBE,
                    encoder: str = "ACF's encoder") -> str:
    """Rung (h) on ``domain``: the encoder trained on the true factors (the probe; ``variant``
    names the stored rung, ``encoder`` says which encoder it trains) against ACF and Markov of
    rung (d) on the same data, and against the thesis's ACF; the factors it recovers."""
    name = _name("h", domain, variant)
    probe = diag_seeds(records, name, _ladder.PROBE)
    if probe is None:
        return f"rung (h) on {domain} ({encoder} trained on the true factors) is not yet run"
    thesis = TABLE_3_2["acf"][domain]["diag"][0]
    reference = _name("d", domain, "ours")
    others = [f"{label} {_fmt(d)}" for label, d in (("ACF", diag_seeds(records, reference)),
                                                     ("Markov", diag_seeds(records, reference, "markov"))) if d]
    found = recovered(records, name, _ladder.PROBE) or []
    missed = [f for f in records[name]["values"]["data"]["factor_names"] if f not in found]
    text = (f"trained with {_possessive(domain)} true factors as its targets, {encoder} reaches a diag of {_fmt(probe)} "
            f"on the same pixels, data and budget (" + "; ".join([*others, f"the thesis's ACF {thesis:.3f}"])
            + f"), recovering {', '.join(found) or 'no factor'}" + (f" but not {', '.join(missed)}" if missed else ""))
    if min(probe) >= thesis:
        return text + ("; so these images show this encoder enough of the factors for the thesis's score, and "
                       "what falls short is what the objectives make it learn")
    return text + ("; so even with the answers as targets this encoder does not reach the thesis's score from "
                   "these images at this budget: perception bounds every objective trained this way")


def verdicts(records: Records) -> dict[str, str]:
    """Sentences for the chapter, keyed by glue name; each says "not yet run" where data lack."""
    out: dict[str, str] = {f"ch03_ladder_g_{domain}": markov_verdict(records, domain) for domain in ("grid2d", "taxi")}
    defined = _ladder.ladder()
    for domain in ("taxi", "doorkey", "fourrooms"):
        ref = _ladder.REFERENCE_PROTOCOL.get(domain)  # FourRooms has our protocol only
        thesis = TABLE_3_2["acf"][domain]["diag"][0]
        pixels = diag_by_seed(records, _name("d", domain, "ours"))
        gap = None if pixels is None else thesis - float(np.mean(list(pixels.values())))

        # Rung (a): does the objective identify the true factors without perception?
        mixed = {p: _vs_markov(records, _name("a", domain, p)) for p in ("ours", ref) if p}
        if mixed["ours"] is None:
            out[f"ch03_ladder_a_{domain}"] = f"rung (a) on {domain} is not yet run"
        else:
            text = f"on {_possessive(domain)} true factors through the mixing, with our data {mixed['ours']}"
            if mixed.get(ref) is not None:
                text += f", and with the {ref} protocol's data {mixed[ref]}"
            if pixels is not None:
                change = effect(diag_by_seed(records, _name("a", domain, "ours")), pixels)
                text += "; " + _shift(change, "removing perception moves ACF's diag")
            out[f"ch03_ladder_a_{domain}"] = text

        # Which factors does ACF recover, with and without perception, on our data?
        found = {inputs: recovered(records, _name(rung, domain, "ours")) for rung, inputs in
                 (("a", "the mixed factors"), ("d", "pixels"))}
        said = [f"from {inputs} it recovers {', '.join(f) or 'none'}" for inputs, f in found.items() if f is not None]
        markov_found = recovered(records, _name("a", domain, "ours"), "markov")
        if markov_found is not None:
            said.append(f"Markov from the mixed factors recovers {', '.join(markov_found) or 'none'}")
        out[f"ch03_ladder_factors_{domain}"] = (
            f"on our {domain} data (aligned R² above {RECOVERED_R2} in every seed), " + "; ".join(said)
            if said else f"the recovered {domain} factors cannot be listed yet (rungs a and d not run)")

        # The data: which factor is most a function of the others in our data, and in the reference's?
        stats = {row["protocol"]: row for row in statistics_rows(records, domain)}
        if ref is None:
            pass
        elif {"ours", ref} <= set(stats):
            keys = [k for k in stats["ours"] if k.startswith("b ")]
            top = max(keys, key=lambda k: stats["ours"][k])
            out[f"ch03_ladder_b_{domain}"] = (
                f"in our {domain} data the factor most determined by the others is {top[2:]} "
                f"(b = {stats['ours'][top]:.3f}), against b = {stats[ref][top]:.3f} under the {ref} protocol")
        else:
            out[f"ch03_ladder_b_{domain}"] = f"the {domain} protocols' data statistics are not yet run"

        # Rung (d): the data protocol, with perception.
        both = {p: _vs_markov(records, _name("d", domain, p)) for p in ("ours", ref) if p}
        if ref is None:
            out[f"ch03_ladder_d_{domain}"] = (f"on {_possessive(domain)} pixels, with our data {both['ours']}" if both["ours"]
                                              else f"rung (d) on {domain} is not yet run")
        elif both["ours"] is None or both[ref] is None:
            out[f"ch03_ladder_d_{domain}"] = f"rung (d) on {domain} is not yet run in full"
        else:
            change = effect(diag_by_seed(records, _name("d", domain, ref)), pixels)
            share = f" ({change[0] / gap:.0%} of the gap to the thesis)" if change and gap > 0 else ""
            out[f"ch03_ladder_d_{domain}"] = (
                f"on {_possessive(domain)} pixels, with our data {both['ours']}; with the {ref} protocol's data "
                f"{both[ref]}; " + _shift(change, "the protocol moves ACF's diag") + share)

        # Rung (b) where it trains both methods: the CNN encoder against the MLP of rung (d).
        cnn = defined.get(_name("b", domain, "cnn"))
        if cnn is not None and len(cnn.methods) > 1:
            out[f"ch03_ladder_cnn_{domain}"] = cnn_verdict(records, domain)

        out[f"ch03_ladder_h_{domain}"] = ceiling_verdict(records, domain)
        if _name("d", domain, "fixed_layout") in defined:
            out[f"ch03_ladder_layout_{domain}"] = protocol_verdict(records, domain, "fixed_layout",
                                                                   "with one fixed layout for every episode")
        if _name("h", domain, f"{_ladder.PROBE}_cnn") in defined:
            out[f"ch03_ladder_h_cnn_{domain}"] = ceiling_verdict(records, domain, f"{_ladder.PROBE}_cnn",
                                                                 "a CNN encoder in place of ACF's MLP")
        if _name("b", domain, "unbounded") in defined:
            out[f"ch03_ladder_unbounded_{domain}"] = acf_variant_verdict(
                records, domain, "b", "unbounded", "with linear latents instead of tanh")
        for variant, change in RUNG_E_CHANGES.items():
            if _name("e", domain, variant) in defined:
                out[f"ch03_ladder_e_{variant}_{domain}"] = acf_variant_verdict(records, domain, "e", variant, change)
        if _name("f", domain, "zeta_as_written") in defined:
            out[f"ch03_ladder_zeta_{domain}"] = acf_variant_verdict(
                records, domain, "f", "zeta_as_written", "with ζ as Algorithm 1's line 8 writes it")
        if _name("f", domain, "zeta_as_written_tuned") in defined:
            out[f"ch03_ladder_zeta_tuned_{domain}"] = tuned_variant_verdict(
                records, domain, "f", "zeta_as_written_tuned", "with ζ as Algorithm 1's line 8 writes it")
        if domain == "doorkey":
            out["ch03_ladder_combo_doorkey"] = acf_variant_verdict(
                records, domain, "b", "unbounded_all_negatives",
                "with linear latents and all in-batch negatives together")

        # Which change closes the most of the gap?
        if gap is None:
            out[f"ch03_ladder_gap_{domain}"] = f"the {domain} gap cannot be measured yet (rung d not run)"
            out[f"ch03_ladder_conclusion_{domain}"] = f"on {domain} the ladder cannot conclude yet"
            continue
        changes = {}
        for name, rung in _ladder.ladder().items():
            reference = _reference(rung)
            values = diag_by_seed(records, name)
            # a rung on a tuned pick measures a change against that pick, not against the gap's rung (d)
            if (rung.domain != domain or rung.inputs != "pixels" or reference is None or values is None
                    or rung.tuned_reference):
                continue
            ref_values = diag_by_seed(records, reference)
            change = None if ref_values is None else effect(values, ref_values)
            if change is not None:
                changes[f"({rung.rung}) {rung.variant}"] = change
        out[f"ch03_ladder_conclusion_{domain}"] = _conclusion(records, domain, gap, changes)
        text = (f"our quick ACF on {domain} pixels averages {np.mean(list(pixels.values())):.3f} against "
                f"the thesis's {thesis:.3f}, a gap of {gap:+.3f}")
        if changes:
            best = max(changes, key=lambda k: changes[k][0])
            closes = "closes" if changes[best][0] >= gap else "does not close"
            text += (f"; of the {_count(len(changes), 'change')} run on pixels, "
                     + _shift(changes[best], f"{best} moves ACF the most,") + f", and {closes} it")
        out[f"ch03_ladder_gap_{domain}"] = text
    return out
