"""Which estimators a scene admits, as renderer-key overrides, and how its
reference image is made.

Every estimator estimates the same image: the scene's own problem.
- type = "polygonal": shadowed when the scene traces shadows (`traceShadows`,
  or a method that always does: controlVariates, ratio); otherwise the
  unshadowed image, whose closed form (method = "analytic") is the
  reference.  Estimators that cannot estimate that image are left out
  (controlVariates and ratio always trace shadows).
- type = "direct": every sampling strategy; there is no closed form, so the
  reference is a long render (MIS), made once and cached.
"""

from dataclasses import dataclass, field


@dataclass
class Estimator:
    name: str
    overrides: dict
    description: str


@dataclass
class Plan:
    kind: str                       # renderer.type
    estimators: list
    skipped: list = field(default_factory=list)   # (name, reason)
    reference: dict = field(default_factory=dict)  # overrides of the reference render
    closed_form: bool = False       # the reference is exact (one pass, no jitter)
    problem: str = ""               # what every estimator estimates, in words
    common: dict = field(default_factory=dict)     # overrides applied to every render


def _has_phong(desc):
    return any(m.is_phong for m in desc.materials if not m.is_emitter)


def _polygonal_plan(desc, samples):
    r = desc.renderer
    shadowed = bool(r["traceShadows"]) or r["method"] in ("controlVariates", "ratio")
    bonus = bool(r["bonus"]) and _has_phong(desc)
    alpha = r["alpha"] if r["alpha"] != "auto" else 1.0
    common = {"renderer.type": "polygonal", "renderer.realtime": False, "renderer.test": False,
              "renderer.spp": 1, "renderer.bonus": bonus}
    if not shadowed:
        # Compare at the closed form's pixel centres: no camera jitter.
        common["renderer.pixelJitter"] = False
    shading = "diffuse + analytic Phong" if bonus else "diffuse"
    estimators = []
    skipped = []

    def add(name, description, **keys):
        estimators.append(Estimator(name, {f"renderer.{k}": v for k, v in keys.items()}, description))

    for sampling, suffix in (("area", ""), ("solidAngle", "_solidAngle")):
        add("area" + suffix, f"{sampling} light sampling, {samples} samples/pass"
            + (", shadow rays" if shadowed else ", unshadowed"),
            method="area", traceShadows=shadowed, emitterSamples=samples, lightSampling=sampling)
    if shadowed:
        for sampling, suffix in (("area", ""), ("solidAngle", "_solidAngle")):
            add("controlVariates" + suffix, f"alpha = {alpha:g}, {sampling} sampling, {samples} samples/pass",
                method="controlVariates", alpha=alpha, visSamples=samples, lightSampling=sampling)
        for sampling, suffix in (("area", ""), ("solidAngle", "_solidAngle")):
            if samples >= 2:
                add("controlVariates_auto" + suffix,
                    f"per-pixel regression alpha, {sampling} sampling, {samples} samples/pass",
                    method="controlVariates", alpha="auto", visSamples=samples, lightSampling=sampling)
            else:
                skipped.append(("controlVariates_auto" + suffix,
                                "alpha = auto needs at least 2 samples per pass (--samples)"))
        for sampling, suffix in (("area", ""), ("solidAngle", "_solidAngle")):
            add("ratio" + suffix, f"Heitz et al. 2018 ratio, {sampling} sampling, {samples} samples/pass",
                method="ratio", visSamples=samples, lightSampling=sampling)
        reference = {"renderer.method": "controlVariates", "renderer.alpha": 1.0,
                     "renderer.lightSampling": "area"}
        problem = f"shadowed direct light from polygonal emitters ({shading})"
        closed_form = False
    else:
        for name in ("controlVariates", "controlVariates_solidAngle", "controlVariates_auto",
                     "ratio", "ratio_solidAngle"):
            skipped.append((name, "traces shadows, but this scene's image is unshadowed "
                                  "(renderer.traceShadows = false)"))
        reference = {"renderer.method": "analytic"}
        problem = f"unshadowed direct light from polygonal emitters ({shading})"
        closed_form = True
    skipped.append(("analytic", "closed form: the reference" if closed_form
                    else "closed form ignores shadows: not an estimator of this image"))
    return Plan("polygonal", estimators, skipped, reference, closed_form, problem, common)


def _direct_plan(desc, samples):
    glossy = _has_phong(desc)
    common = {"renderer.type": "direct", "renderer.realtime": False, "renderer.test": False,
              "renderer.spp": 1}
    estimators = []
    skipped = []
    light = {"renderer.emitterSamples": samples, "renderer.bsdfSamples": 0}
    bsdf = {"renderer.emitterSamples": 0, "renderer.bsdfSamples": samples}
    both = {"renderer.emitterSamples": samples, "renderer.bsdfSamples": samples}
    for strategy, counts, what in (("area", light, "emitter area sampling"),
                                   ("solidAngle", light, "emitter solid-angle (cone) sampling"),
                                   ("cosineHemisphere", bsdf, "cosine-hemisphere sampling"),
                                   ("bsdf", bsdf, "BSDF sampling"),
                                   ("mis", both, "balance-heuristic MIS, solid angle + BSDF")):
        if strategy == "bsdf" and not glossy:
            skipped.append(("bsdf", "no glossy material: BSDF sampling is cosine-hemisphere sampling"))
            continue
        n = f"{samples} + {samples}" if strategy == "mis" else f"{samples}"
        estimators.append(Estimator(strategy, {"renderer.samplingStrategy": strategy, **counts},
                                    f"{what}, {n} samples/pass"))
    if glossy:
        estimators.append(Estimator("mis_power", {"renderer.samplingStrategy": "mis",
                                                  "renderer.misHeuristic": "power", **both},
                                    f"power-heuristic MIS, {samples} + {samples} samples/pass"))
    else:
        skipped.append(("mis_power", "no glossy material: heuristics differ little"))
    reference = {"renderer.samplingStrategy": "mis", "renderer.misHeuristic": "balance"}
    problem = "direct illumination (" + ("diffuse + Phong" if glossy else "diffuse") + ")"
    return Plan("direct", estimators, skipped, reference, False, problem, common)


def plan_for(desc, samples=4, samplers=("sobol",)):
    """Every estimator with each of `samplers`; the first keeps the plain
    name, the others add theirs (area, area_independent, ...)."""
    kind = desc.renderer["type"]
    if kind == "polygonal":
        plan = _polygonal_plan(desc, samples)
    elif kind == "direct":
        plan = _direct_plan(desc, samples)
    else:
        from ..errors import ClrenderError
        raise ClrenderError(f"no error report for renderer type {kind!r}", desc.path, "renderer.type")
    plan.estimators = [Estimator(e.name if i == 0 else f"{e.name}_{sampler}",
                                 dict(e.overrides, **{"renderer.sampler": sampler}),
                                 f"{e.description}, {sampler} sampler")
                       for e in plan.estimators for i, sampler in enumerate(samplers)]
    return plan


def select(plan, methods):
    """Keep the estimators named in `methods` (names or prefixes ending in
    '*'); unknown names are an error listing the known ones."""
    if not methods:
        return plan
    from ..errors import ClrenderError
    known = [e.name for e in plan.estimators]
    kept = []
    for pattern in methods:
        if pattern.endswith("*"):
            hits = [n for n in known if n.startswith(pattern[:-1])]
        else:
            hits = [n for n in known if n == pattern]
        if not hits:
            left_out = dict(plan.skipped)
            why = f" (left out: {left_out[pattern]})" if pattern in left_out else ""
            raise ClrenderError(f"no estimator {pattern!r} for this scene{why}; "
                                f"available: {', '.join(known)}", key="--methods")
        kept += [h for h in hits if h not in kept]
    plan.estimators = [e for e in plan.estimators if e.name in kept]
    return plan
