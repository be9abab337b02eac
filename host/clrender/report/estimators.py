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
The estimators and their variants are the registry's (integrators/registry.py).

Beside them, the two curves a user gets without a search (`Plan.automatic`):
`auto` (renderer.method = "auto": a pilot picks the estimator and light
samples, auto_estimator.py) and `adaptive` (renderer.adaptive = true,
separate renders to a sequence of target errors, adaptive.py).  They keep
the scene's own light samples, spp (the pilot's budget) and light sampling,
not the report's --samples.
"""

from dataclasses import dataclass, field

from ..integrators import registry
from ..phong_lobe import has_phong


@dataclass
class PlannedEstimator:
    """One render configuration the report compares: an estimator (a
    registry entry's report variant, or an automatic curve) as renderer-key
    overrides of the scene."""
    name: str
    overrides: dict
    description: str
    kind: str = "fixed"             # "fixed", or the automatic curves' "auto" / "adaptive"


@dataclass
class Plan:
    kind: str                       # renderer.type
    estimators: list
    skipped: list = field(default_factory=list)   # (name, reason)
    reference: dict = field(default_factory=dict)  # overrides of the reference render
    closed_form: bool = False       # the reference is exact (one pass, no jitter)
    problem: str = ""               # what every estimator estimates, in words
    common: dict = field(default_factory=dict)     # overrides applied to every render
    automatic: list = field(default_factory=list)  # PlannedEstimators of kind "auto" and "adaptive"


@dataclass
class _Context:
    """What a report variant's keys and description are made from."""
    samples: object                 # per pass: a count, or "n + n" in a description
    shadowed: bool = False
    alpha: float = 1.0
    sampling: str = "area"

    @property
    def shadows(self):
        return ", shadow rays" if self.shadowed else ", unshadowed"


def _estimator(entry, variant, context, keys, suffix=""):
    keys = dict(keys, **(variant.keys(context) if variant.keys else {}))
    return PlannedEstimator(entry.name + variant.suffix + suffix,
                            {"renderer." + k: v for k, v in keys.items()},
                            variant.description.format(**vars(context), shadows=context.shadows))


def _polygonal_plan(desc, samples):
    r = desc.renderer
    shadowed = bool(r["traceShadows"]) or (r["method"] != "auto"
                                           and registry.lookup("polygonal", r["method"]).always_shadowed)
    bonus = bool(r["bonus"]) and has_phong(desc)
    alpha = r["alpha"] if r["alpha"] != "auto" else 1.0
    common = {"renderer.type": "polygonal", "renderer.realtime": False, "renderer.test": False,
              "renderer.spp": 1, "renderer.bonus": bonus}
    if not shadowed:
        # Compare at the closed form's pixel centres: no camera jitter.
        common["renderer.pixelJitter"] = False
    shading = "diffuse + analytic Phong" if bonus else "diffuse"
    estimators = []
    skipped = []
    for entry in registry.estimators("polygonal"):
        for variant in entry.report:
            for sampling, suffix in (("area", ""), ("solidAngle", "_solidAngle")):
                name = entry.name + variant.suffix + suffix
                if entry.always_shadowed and not shadowed:
                    skipped.append((name, "traces shadows, but this scene's image is unshadowed "
                                          "(renderer.traceShadows = false)"))
                elif samples < variant.min_samples:
                    skipped.append((name, variant.too_few_samples))
                else:
                    keys = {"method": entry.name, entry.samples_key: samples, "lightSampling": sampling}
                    estimators.append(_estimator(entry, variant, _Context(samples, shadowed, alpha, sampling),
                                                 keys, suffix))
    closed_form = not shadowed
    exact = next(e for e in registry.estimators("polygonal") if e.closed_form)
    if shadowed:
        reference = {"renderer.method": "controlVariates", "renderer.alpha": 1.0,
                     "renderer.lightSampling": "area"}
        problem = f"shadowed direct light from polygonal emitters ({shading})"
    else:
        reference = {"renderer.method": exact.name}
        problem = f"unshadowed direct light from polygonal emitters ({shading})"
    skipped.append((exact.name, "closed form: the reference" if closed_form
                    else "closed form ignores shadows: not an estimator of this image"))
    plan = Plan("polygonal", estimators, skipped, reference, closed_form, problem, common)
    own = {"renderer.spp": r["spp"], "renderer.lightSampling": r["lightSampling"]}
    if shadowed:
        # A numeric alpha: the scene's alpha = "auto" would stop the pilot's
        # other candidates (alpha = "auto" is controlVariates' alone).
        auto = dict(own, **{"renderer.method": "auto", "renderer.traceShadows": True,
                            "renderer.alpha": alpha})
        plan.automatic = [
            PlannedEstimator("auto", auto, "method = auto: a timed pilot picks the estimator and light "
                                           "samples, then that estimator's passes, shadow rays", "auto"),
            PlannedEstimator("adaptive", dict(auto, **{"renderer.adaptive": True}),
                             "adaptive sampling, renders to targets of relMSE, method = auto, shadow rays",
                             "adaptive")]
        return plan
    skipped.append(("auto", "the image is unshadowed: method = auto renders the closed form, the reference"))
    if r["method"] in ("auto", exact.name):
        skipped.append(("adaptive", f"the scene's own estimator (method = {r['method']}) is the closed "
                                    "form, the reference"))
    else:
        plan.automatic = [PlannedEstimator("adaptive", dict(own, **{"renderer.adaptive": True}),
                                           f"adaptive sampling, renders to targets of relMSE, the scene's "
                                           f"method = {r['method']}, unshadowed", "adaptive")]
    return plan


def _direct_plan(desc, samples):
    glossy = has_phong(desc)
    common = {"renderer.type": "direct", "renderer.realtime": False, "renderer.test": False,
              "renderer.spp": 1}
    estimators = []
    skipped = []
    for entry in registry.estimators("direct"):
        counts = {"emitterSamples": samples if entry.samples_emitters else 0,
                  "bsdfSamples": samples if entry.samples_bsdf else 0}
        per_pass = f"{samples} + {samples}" if entry.samples_emitters and entry.samples_bsdf else samples
        for variant in entry.report:
            if variant.needs_glossy and not glossy:
                skipped.append((entry.name + variant.suffix, variant.needs_glossy))
            else:
                estimators.append(_estimator(entry, variant, _Context(per_pass),
                                             {"samplingStrategy": entry.name, **counts}))
    reference = {"renderer.samplingStrategy": "mis", "renderer.misHeuristic": "balance"}
    problem = "direct illumination (" + ("diffuse + Phong" if glossy else "diffuse") + ")"
    skipped.append(("auto", "method = auto picks among polygonal estimators; this scene is "
                            "renderer.type = direct"))
    adaptive = PlannedEstimator("adaptive", {"renderer.spp": desc.renderer["spp"], "renderer.adaptive": True},
                                f"adaptive sampling, renders to targets of relMSE, the scene's samplingStrategy "
                                f"{desc.renderer['samplingStrategy']}", "adaptive")
    return Plan("direct", estimators, skipped, reference, False, problem, common, [adaptive])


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
    plan.estimators = _with_samplers(plan.estimators, samplers)
    plan.automatic = _with_samplers(plan.automatic, samplers)
    return plan


def _with_samplers(estimators, samplers):
    return [PlannedEstimator(e.name if i == 0 else f"{e.name}_{sampler}",
                             dict(e.overrides, **{"renderer.sampler": sampler}),
                             f"{e.description}, {sampler} sampler", e.kind)
            for e in estimators for i, sampler in enumerate(samplers)]


def select(plan, methods):
    """Keep the estimators named in `methods` (names or prefixes ending in
    '*'); unknown names are an error listing the known ones."""
    if not methods:
        return plan
    from ..errors import ClrenderError
    known = [e.name for e in plan.estimators + plan.automatic]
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
    plan.automatic = [e for e in plan.automatic if e.name in kept]
    return plan
