"""Do the evaluation shifts lie inside what a training randomisation draws? The protocol of issue 59.

    overlaps(load_randomization("photometric"))   # [] when every evaluation shift stays unseen

The rule: every value of every evaluation shift (sim/shifts, each severity) lies outside the range
its randomisation family draws from, or the family is left out (absent, or ``p`` 0). Values that
leave the image as it is (a white-balance channel of 1, a camera offset of 0) are not values of
the shift. What counts as inside, per family (sim.randomize draws uniformly in [low, high]):

- ``light``: the direction's x and y in ``direction_xy``, z in ``direction_z``; ``diffuse``,
  ``ambient``, ``specular`` in theirs; shadows when ``shadow_p`` > 0;
- ``white_balance``: a channel in ``range``; ``gain``: in ``range``; ``noise``: the std in ``std``;
  ``jpeg``: the quality in ``quality``; ``blur``: the size in ``size`` (either kind: the family
  draws both);
- ``camera``: an eye or target offset with |v| <= ``eye`` / ``target``, a roll with |v| <= ``roll``;
- ``textures``: any part's base channel in ``base``, its rings in ``rings``, its grain / base ratio
  in ``grain_ratio``;
- ``distractors``: their count in ``count``, a side in ``size``.

A randomisation file may carry ``"overlaps_evaluation": "<why>"`` (one kept to retrain weights
made before this rule); it is then reported as in distribution, not refused.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping


def _inside(v: float, r) -> bool:
    return float(r[0]) <= float(v) <= float(r[1])


def _present(fams: Mapping[str, Mapping[str, Any]], name: str) -> Mapping[str, Any] | None:
    fam = fams.get(name)
    return fam if fam is not None and float(fam.get("p", 1.0)) > 0 else None


def shift_overlaps(families: Mapping[str, Mapping[str, Any]], settings: Mapping[str, Any]) -> list[str]:
    """The values of one shift severity's ``settings`` that lie inside ``families``' ranges."""
    out: list[str] = []

    def check(label: str, v, fam: Mapping[str, Any] | None, key: str) -> None:
        if fam is not None and key in fam and _inside(v, fam[key]):
            out.append(f"{label} {v:g} inside {key} [{fam[key][0]:g}, {fam[key][1]:g}]")

    light = settings.get("light")
    if light:
        fam = _present(families, "light")
        if "direction" in light:
            x, y, z = light["direction"]
            check("light direction x", x, fam, "direction_xy")
            check("light direction y", y, fam, "direction_xy")
            check("light direction z", z, fam, "direction_z")
        for k in ("diffuse", "ambient", "specular"):
            if k in light:
                check(f"light {k}", light[k], fam, k)
        if light.get("shadow") and fam is not None and float(fam.get("shadow_p", 0)) > 0:
            out.append(f"light shadows, drawn with shadow_p {fam['shadow_p']:g}")
    if "white_balance" in settings:
        fam = _present(families, "white_balance")
        for i, c in enumerate(settings["white_balance"]):
            if c != 1.0:
                check(f"white balance channel {i}", c, fam, "range")
    if "gain" in settings:
        check("gain", settings["gain"], _present(families, "gain"), "range")
    if "noise_std" in settings:
        check("noise std", settings["noise_std"], _present(families, "noise"), "std")
    if "jpeg_quality" in settings:
        check("jpeg quality", settings["jpeg_quality"], _present(families, "jpeg"), "quality")
    if "blur" in settings:
        check(f"{settings['blur'].get('kind', 'blur')} blur size", settings["blur"]["size"],
              _present(families, "blur"), "size")
    cam = settings.get("camera")
    fam = _present(families, "camera")
    if cam and fam is not None:
        for key, limit in (("eye", "eye"), ("target", "target")):
            for i, v in enumerate(cam.get(key, ())):
                if v != 0 and limit in fam and abs(v) <= float(fam[limit]):
                    out.append(f"camera {key}[{i}] {v:g} inside +-{fam[limit]:g}")
        roll = cam.get("roll", 0)
        if roll and "roll" in fam and abs(roll) <= float(fam["roll"]):
            out.append(f"camera roll {roll:g} inside +-{fam['roll']:g}")
    tex = settings.get("textures")
    fam = _present(families, "textures")
    if tex and fam is not None:
        for part, t in tex.items():
            for i, c in enumerate(t.get("base", ())):
                check(f"{part} texture base[{i}]", c, fam, "base")
            if "rings" in t:
                check(f"{part} texture rings", t["rings"], fam, "rings")
            base, grain = t.get("base"), t.get("grain")
            if base and grain:
                for i, (b, g) in enumerate(zip(base, grain)):
                    if b:
                        check(f"{part} texture grain ratio[{i}]", g / b, fam, "grain_ratio")
    dis = settings.get("distractors")
    fam = _present(families, "distractors")
    if dis and fam is not None:
        check("distractor count", len(dis), fam, "count")
        for j, d in enumerate(dis):
            for i, s in enumerate(d.get("size", ())):
                check(f"distractor {j} size[{i}]", s, fam, "size")
    return out


def overlaps(randomization, shifts: Iterable[str] | None = None) -> list[str]:
    """Every evaluation-shift value inside ``randomization``'s ranges, as ``"shift:severity: what"``."""
    from sim.shift_spec import CLEAN, SEVERITIES, list_shifts, load_shift

    out = []
    for name in shifts if shifts is not None else [s for s in list_shifts() if s != CLEAN]:
        for sev in SEVERITIES:
            shift = load_shift(f"{name}:{sev}")
            out += [f"{name}:{sev}: {what}" for what in shift_overlaps(randomization.families, shift.settings)]
    return out


def main(argv=None) -> int:
    """``python -m sim.shift_overlap [NAME ...]``: each randomisation's values of evaluation shifts inside its
    ranges (default: every randomisation found); exit 1 when one that does not say why has any."""
    import argparse

    from sim.randomize import NONE, list_randomizations, load_randomization

    ap = argparse.ArgumentParser(prog="python -m sim.shift_overlap", description=main.__doc__.split(":")[0])
    ap.add_argument("names", nargs="*", help="randomisations (default: all)")
    a = ap.parse_args(argv)
    bad = 0
    for name in a.names or [n for n in list_randomizations() if n != NONE]:
        try:
            r = load_randomization(name)
        except ValueError as e:
            ap.error(str(e))
        found = overlaps(r)
        flag = f" (allowed: {r.overlaps_evaluation})" if r.overlaps_evaluation else ""
        print(f"{r.name}: {len(found)} evaluation-shift values inside its ranges{flag if found else ''}")
        for what in found:
            print(f"  {what}")
        bad += bool(found) and not r.overlaps_evaluation
    return 1 if bad else 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
