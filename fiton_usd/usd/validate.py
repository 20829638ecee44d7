"""Validation of avatar, garment and look stages: USD's own validators plus fiton's rules.

fiton's rules are small named checks registered in USD's ``UsdValidation``
registry from Python, so they run in the same ``ValidationContext`` as USD's
own (UsdSkel's, UsdGeom's, UsdShade's, the core and utility validators). Each
rule has a one-line doc and reports findings whose messages name the prim in
``<…>``; rules never raise.

When NVIDIA's Omniverse Asset Validator is installed (``pip install
'fiton-usd[validate]'``: ``omni.asset_validator``, built on USD's
ComplianceChecker), its default rules run too, as an independent reader of the
asset (crate files for heavy data, indexed primvars, kinds, extents, …); their
findings are reported as ours, named ``omniAssetValidator:<Rule>``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, UsdValidation

from ..constants import WEIGHT_SUM_TOLERANCE
from ..errors import InputError
from ._schemas import AVATAR_API, GARMENT_API

log = logging.getLogger(__name__)

__all__ = ["Finding", "RULES", "USD_KEYWORDS", "validate_stage", "open_stage", "rule_docs",
           "asset_validator_findings", "ASSET_VALIDATOR_PREFIX"]

#: Keywords of USD's own validators that apply to our assets.
USD_KEYWORDS = ("UsdCoreValidators", "UsdGeomValidators", "UsdSkelValidators",
                "UsdShadeValidators", "UsdUtilsValidators")
FITON_KEYWORD = "FitonValidators"
_PREFIX = "fitonValidators:"
#: Rule names of the Omniverse Asset Validator's findings start with this.
ASSET_VALIDATOR_PREFIX = "omniAssetValidator:"
#: The extra that installs the Omniverse Asset Validator.
ASSET_VALIDATOR_EXTRA = "validate"
_missing_said = False
#: |det| below this makes a bind transform singular.
_SINGULAR_DET = 1e-12


@dataclass(frozen=True)
class Finding:
    """One finding: the rule that made it, ``error``, ``warning`` or ``info`` (what a step did), where, what."""

    rule: str
    severity: str
    site: str
    message: str

    def __str__(self) -> str:
        return f"{self.severity.upper()} [{self.rule}] {self.message}"


@dataclass(frozen=True)
class _Rule:
    name: str
    doc: str
    kind: str  # "prim" or "stage"
    check: Callable


def _error(rule: str, prim_or_stage, path, message: str, warn: bool = False):
    stage = prim_or_stage if isinstance(prim_or_stage, Usd.Stage) else prim_or_stage.GetStage()
    kind = UsdValidation.ValidationErrorType.Warn if warn else UsdValidation.ValidationErrorType.Error
    return UsdValidation.ValidationError(
        rule, kind, [UsdValidation.ValidationErrorSite(stage, Sdf.Path(str(path)))], message)


# ------------------------------------------------------------------------------- rules
def _skinning_primvars(prim):
    binding = UsdSkel.BindingAPI(prim)
    return binding, binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()


def _num_joints(prim) -> int | None:
    binding = UsdSkel.BindingAPI(prim)
    own = binding.GetJointsAttr().Get() if binding.GetJointsAttr() else None
    if own:
        return len(own)
    p = prim
    while p and not p.IsPseudoRoot():
        rel = UsdSkel.BindingAPI(p).GetSkeletonRel()
        targets = rel.GetTargets() if rel else []
        if targets:
            skel = UsdSkel.Skeleton(prim.GetStage().GetPrimAtPath(targets[0]))
            joints = skel.GetJointsAttr().Get() if skel else None
            return len(joints) if joints else None
        p = p.GetParent()
    return None


def check_skin_influences(prim, time_range):
    """Joint indices lie in the skeleton's range and each vertex's weights are >= 0 and sum to 1."""
    if not prim.IsA(UsdGeom.Mesh) or not prim.HasAPI(UsdSkel.BindingAPI):
        return []
    _, indices_pv, weights_pv = _skinning_primvars(prim)
    if not indices_pv or not weights_pv or not indices_pv.HasAuthoredValue():
        return []
    path = prim.GetPath()
    rule = "SkinInfluences"
    out = []
    indices = np.asarray(indices_pv.Get() or [], dtype=np.int64)
    weights = np.asarray(weights_pv.Get() or [], dtype=np.float64)
    n = _num_joints(prim)
    if n is None:
        out.append(_error(rule, prim, path, f"<{path}> has skin influences but no bound skeleton "
                          "(skel:skeleton on the SkelRoot) or skel:joints to index"))
    elif indices.size and (indices.min() < 0 or indices.max() >= n):
        bad = indices[(indices < 0) | (indices >= n)][0]
        out.append(_error(rule, prim, path, f"<{path}>: joint index {int(bad)} is outside 0..{n - 1}"))
    size = indices_pv.GetElementSize()
    if weights.size and size > 0 and weights.size % size == 0:
        if weights.min() < 0:
            out.append(_error(rule, prim, path, f"<{path}>: negative skin weight {weights.min():g}"))
        sums = weights.reshape(-1, size).sum(axis=1)
        worst = int(np.argmax(np.abs(sums - 1)))
        if abs(sums[worst] - 1) > WEIGHT_SUM_TOLERANCE:
            out.append(_error(rule, prim, path, f"<{path}>: skin weights of vertex {worst} sum to "
                              f"{sums[worst]:.6f}, not 1 (UsdSkel does not normalise; see "
                              "UsdSkel.NormalizeWeights)"))
    return out


def check_element_size(prim, time_range):
    """jointIndices and jointWeights share interpolation and elementSize and fit the point count."""
    if not prim.IsA(UsdGeom.Mesh) or not prim.HasAPI(UsdSkel.BindingAPI):
        return []
    _, ip, wp = _skinning_primvars(prim)
    if not ip or not wp or not ip.HasAuthoredValue() or not wp.HasAuthoredValue():
        return []
    path, rule = prim.GetPath(), "ElementSize"
    out = []
    if ip.GetElementSize() != wp.GetElementSize() or ip.GetInterpolation() != wp.GetInterpolation():
        out.append(_error(rule, prim, path, f"<{path}>: jointIndices (elementSize {ip.GetElementSize()}, "
                          f"{ip.GetInterpolation()}) and jointWeights (elementSize {wp.GetElementSize()}, "
                          f"{wp.GetInterpolation()}) disagree"))
        return out
    points = UsdGeom.Mesh(prim).GetPointsAttr().Get()
    npts = 0 if points is None else len(points)
    size = ip.GetElementSize()
    expected = size if ip.GetInterpolation() == UsdGeom.Tokens.constant else npts * size
    for label, pv in (("jointIndices", ip), ("jointWeights", wp)):
        count = len(pv.Get() or [])
        if count != expected:
            out.append(_error(rule, prim, path, f"<{path}>: {label} has {count} values; "
                              f"{ip.GetInterpolation()} interpolation with elementSize {size} over "
                              f"{npts} points needs {expected}"))
    return out


def check_bind_transforms(prim, time_range):
    """A Skeleton has one invertible bind transform and one rest transform per joint."""
    if not prim.IsA(UsdSkel.Skeleton):
        return []
    skel = UsdSkel.Skeleton(prim)
    path, rule = prim.GetPath(), "BindTransforms"
    joints = skel.GetJointsAttr().Get() or []
    out = []
    for label, attr in (("bindTransforms", skel.GetBindTransformsAttr()),
                        ("restTransforms", skel.GetRestTransformsAttr())):
        value = attr.Get() if attr else None
        if value is None:
            out.append(_error(rule, prim, path, f"<{path}> has no {label}"))
            continue
        if len(value) != len(joints):
            out.append(_error(rule, prim, path, f"<{path}>: {len(value)} {label} for {len(joints)} joints"))
            continue
        if label == "bindTransforms":
            for i, m in enumerate(value):
                if abs(m.GetDeterminant()) < _SINGULAR_DET:
                    out.append(_error(rule, prim, path, f"<{path}>: bind transform of joint "
                                      f"{joints[i]!r} is not invertible (determinant 0)"))
                    break
    return out


def check_blend_shapes(prim, time_range):
    """Blend shape offsets match their point indices (or the mesh's points) in count and range."""
    if not prim.IsA(UsdSkel.BlendShape):
        return []
    shape = UsdSkel.BlendShape(prim)
    path, rule = prim.GetPath(), "BlendShapeOffsets"
    offsets = shape.GetOffsetsAttr().Get() or []
    indices = shape.GetPointIndicesAttr().Get()
    normal_offsets = shape.GetNormalOffsetsAttr().Get()
    parent = prim.GetParent()
    npts = None
    if parent and parent.IsA(UsdGeom.Mesh):
        pts = UsdGeom.Mesh(parent).GetPointsAttr().Get()
        npts = None if pts is None else len(pts)
    out = []
    if indices is not None and len(indices) > 0:
        if len(indices) != len(offsets):
            out.append(_error(rule, prim, path, f"<{path}>: {len(offsets)} offsets for "
                              f"{len(indices)} point indices"))
        if npts is not None and (min(indices) < 0 or max(indices) >= npts):
            out.append(_error(rule, prim, path, f"<{path}>: point index outside the mesh's 0..{npts - 1}"))
    elif npts is not None and len(offsets) != npts:
        out.append(_error(rule, prim, path, f"<{path}>: {len(offsets)} offsets for a mesh of {npts} points "
                          "and no pointIndices"))
    if normal_offsets is not None and len(normal_offsets) not in (0, len(offsets)):
        out.append(_error(rule, prim, path, f"<{path}>: {len(normal_offsets)} normalOffsets for "
                          f"{len(offsets)} offsets"))
    return out


def check_schema_attributes(prim, time_range):
    """FitOnAvatarAPI / FitOnGarmentAPI attributes hold valid values."""
    from ..models.phenotype import PHENOTYPE_NAMES, PHENOTYPE_RANGES

    path, rule = prim.GetPath(), "SchemaAttributes"
    out = []
    if prim.HasAPI(AVATAR_API):
        shape = prim.GetAttribute("fiton:avatar:shape").Get()
        if shape is not None and not all(math.isfinite(v) for v in shape):
            out.append(_error(rule, prim, path, f"<{path}>: fiton:avatar:shape holds non-finite values"))
        names = list(prim.GetAttribute("fiton:avatar:phenotypeNames").Get() or [])
        values = list(prim.GetAttribute("fiton:avatar:phenotypeValues").Get() or [])
        if len(names) != len(values):
            out.append(_error(rule, prim, path, f"<{path}>: {len(names)} phenotype names but "
                              f"{len(values)} values"))
        for name, value in zip(names, values, strict=False):
            if name not in PHENOTYPE_NAMES:
                out.append(_error(rule, prim, path, f"<{path}>: unknown phenotype {name!r}; valid: "
                                  + ", ".join(PHENOTYPE_NAMES)))
            elif not PHENOTYPE_RANGES[name][0] - 1e-6 <= value <= PHENOTYPE_RANGES[name][1] + 1e-6:
                out.append(_error(rule, prim, path, f"<{path}>: phenotype {name}={value:g} is outside "
                                  f"{list(PHENOTYPE_RANGES[name])}"))
        settings = prim.GetAttribute("fiton:avatar:buildSettings").Get()
        try:
            if not isinstance(json.loads(settings or "{}"), dict):
                raise ValueError
        except ValueError:
            out.append(_error(rule, prim, path, f"<{path}>: fiton:avatar:buildSettings is not a JSON object"))
    if prim.HasAPI(GARMENT_API):
        attr = prim.GetAttribute("fiton:garment:category")
        allowed = list(attr.GetMetadata("allowedTokens") or [])
        value = attr.Get()
        if allowed and value not in allowed:
            out.append(_error(rule, prim, path, f"<{path}>: garment category {value!r} is not one of "
                              f"{allowed}"))
        order = prim.GetAttribute("fiton:garment:layerOrder").Get()
        if order is not None and order < 0:
            out.append(_error(rule, prim, path, f"<{path}>: fiton:garment:layerOrder {order} is negative"))
    return out


def check_asset_paths(stage, time_range):
    """Every asset-valued attribute (textures, patterns) resolves to an existing file."""
    out = []
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            if attr.GetTypeName() not in (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray):
                continue
            value = attr.Get()
            values = [value] if isinstance(value, Sdf.AssetPath) else list(value or [])
            for v in values:
                if v is None or not v.path:
                    continue
                if not v.resolvedPath:
                    out.append(_error("AssetPathsResolve", stage, attr.GetPath(),
                                      f"<{attr.GetPath()}>: asset @{v.path}@ does not resolve "
                                      "(missing file?)"))
    return out


def check_stage_metadata(stage, time_range):
    """The stage is Y up, in metres, with a default prim (DESIGN's conventions)."""
    out = []
    root = Sdf.Path.absoluteRootPath
    if not stage.HasAuthoredMetadata("upAxis"):
        out.append(_error("StageMetadata", stage, root, "stage upAxis is not set; fiton assets are Y up"))
    elif UsdGeom.GetStageUpAxis(stage) != UsdGeom.Tokens.y:
        out.append(_error("StageMetadata", stage, root,
                          f"stage upAxis is {UsdGeom.GetStageUpAxis(stage)!r}; fiton assets are Y up"))
    if not stage.HasAuthoredMetadata("metersPerUnit"):
        out.append(_error("StageMetadata", stage, root, "stage metersPerUnit is not set; fiton assets are "
                          "in metres (1)"))
    elif UsdGeom.GetStageMetersPerUnit(stage) != 1.0:
        out.append(_error("StageMetadata", stage, root, "stage metersPerUnit is "
                          f"{UsdGeom.GetStageMetersPerUnit(stage)!r}; fiton assets are in metres (1)"))
    if not stage.GetDefaultPrim():
        out.append(_error("StageMetadata", stage, root, "stage has no defaultPrim; set it to the asset's root"))
    return out


def check_skel_root(stage, time_range):
    """An avatar stage (FitOnAvatarAPI on its default prim) has a SkelRoot binding a Skeleton."""
    prim = stage.GetDefaultPrim()
    if not prim or not prim.HasAPI(AVATAR_API):
        return []
    roots = [p for p in Usd.PrimRange(prim) if p.IsA(UsdSkel.Root)]
    if not roots:
        return [_error("SkelRootPresent", stage, prim.GetPath(),
                       f"<{prim.GetPath()}> is an avatar but holds no SkelRoot")]
    out = []
    for r in roots:
        rel = UsdSkel.BindingAPI(r).GetSkeletonRel()
        targets = rel.GetTargets() if rel else []
        if not targets or not stage.GetPrimAtPath(targets[0]).IsA(UsdSkel.Skeleton):
            out.append(_error("SkelRootPresent", stage, r.GetPath(),
                              f"<{r.GetPath()}> binds no Skeleton (skel:skeleton)"))
    return out


def check_garment_placement(prim, time_range):
    """A look's garment sits under Garments/<its slot>, is a model, and its skinned meshes have own skel:joints."""
    if not prim.HasAPI(GARMENT_API):
        return []
    parent = prim.GetParent()
    if not parent or not parent.GetParent() or parent.GetParent().GetName() != "Garments":
        return []  # a garment asset on its own
    path, rule = prim.GetPath(), "GarmentPlacement"
    out = []
    slot = prim.GetAttribute("fiton:garment:slot").Get()
    if parent.GetName() != slot:
        out.append(_error(rule, prim, path, f"<{path}>: garment of slot {slot!r} is placed under slot "
                          f"{parent.GetName()!r}; put it under Garments/{slot}"))
    if not Usd.ModelAPI(prim).IsModel():
        out.append(_error(rule, prim, path, f"<{path}> is not a model: give it kind component and its "
                          "ancestors kind group or assembly"))
    for child in Usd.PrimRange(prim):
        if child.IsA(UsdGeom.Mesh) and child.HasAPI(UsdSkel.BindingAPI):
            joints = UsdSkel.BindingAPI(child).GetJointsAttr()
            if not joints or not joints.HasAuthoredValue():
                out.append(_error(rule, prim, child.GetPath(), f"<{child.GetPath()}> is skinned without its own "
                                  "skel:joints; garments index the avatar's skeleton through their own joint order",
                                  warn=True))
    return out


RULES = (
    _Rule("SkinInfluences", check_skin_influences.__doc__, "prim", check_skin_influences),
    _Rule("ElementSize", check_element_size.__doc__, "prim", check_element_size),
    _Rule("BindTransforms", check_bind_transforms.__doc__, "prim", check_bind_transforms),
    _Rule("BlendShapeOffsets", check_blend_shapes.__doc__, "prim", check_blend_shapes),
    _Rule("SchemaAttributes", check_schema_attributes.__doc__, "prim", check_schema_attributes),
    _Rule("GarmentPlacement", check_garment_placement.__doc__, "prim", check_garment_placement),
    _Rule("AssetPathsResolve", check_asset_paths.__doc__, "stage", check_asset_paths),
    _Rule("StageMetadata", check_stage_metadata.__doc__, "stage", check_stage_metadata),
    _Rule("SkelRootPresent", check_skel_root.__doc__, "stage", check_skel_root),
)


def _guarded(rule: _Rule) -> Callable:
    # a rule that crashes reports that as its finding instead of aborting the validation
    def run(target, time_range=None):
        try:
            return rule.check(target, time_range)
        except Exception as exc:  # noqa: BLE001 - a validator must not take the run down
            site = target if isinstance(target, Usd.Stage) else target
            path = Sdf.Path.absoluteRootPath if isinstance(target, Usd.Stage) else target.GetPath()
            return [_error(rule.name, site, path, f"rule {rule.name} failed at <{path}>: {exc}")]
    return run


def _register() -> None:
    registry = UsdValidation.ValidationRegistry()
    for rule in RULES:
        name = _PREFIX + rule.name
        if registry.HasValidator(name):
            continue
        meta = UsdValidation.ValidatorMetadata(name=name, doc=rule.doc, keywords=[FITON_KEYWORD])
        if rule.kind == "prim":
            registry.RegisterPrimValidator(meta, _guarded(rule))
        else:
            registry.RegisterStageValidator(meta, _guarded(rule))


def rule_docs(include_usd: bool = True) -> list[tuple[str, str]]:
    """``(name, one-line doc)`` of every rule ``validate_stage`` runs (``--dump-rules``)."""
    _register()
    rows = [(_PREFIX + r.name, " ".join(r.doc.split())) for r in RULES]
    if include_usd:
        registry = UsdValidation.ValidationRegistry()
        for meta in registry.GetValidatorMetadataForKeywords(list(USD_KEYWORDS)):
            if not meta.isSuite:
                rows.append((meta.name, " ".join(meta.doc.split())))
        oav = _asset_validator()
        if oav is not None:
            for rule in oav.ValidationEngine(variants=False).rules:
                doc = " ".join((rule.__doc__ or "").split())
                rows.append((ASSET_VALIDATOR_PREFIX + rule.__name__, doc.split(". ")[0].rstrip(".")))
    return sorted(set(rows))


#: File name endings of the stages :func:`open_stage` suggests in a folder.
_STAGE_SUFFIXES = (".usda", ".usdc", ".usdz")


def _root_layers_in(folder: Path) -> list[Path]:
    """The stages in ``folder`` (and one folder down) worth suggesting: a layer named like its folder
    (``Ada/Ada.usda``), a text layer naming a ``defaultPrim`` (a fiton root layer does; its build
    steps' layers do not) or a package."""

    def is_root(file: Path) -> bool:
        if file.suffix not in _STAGE_SUFFIXES or not file.is_file():
            return False
        if file.stem == file.parent.name or file.suffix == ".usdz":
            return True
        if file.suffix != ".usda":  # crate layers are build steps (body.usdc)
            return False
        try:
            with file.open("rb") as f:
                return b"defaultPrim = " in f.read(16384).split(b"\n)\n", 1)[0]  # in the layer's metadata
        except OSError:
            return False

    try:
        entries = sorted(folder.iterdir())
    except OSError:
        return []
    found = [f for f in entries if is_root(f)]
    if not found:  # a folder of assets (avatars/Ada/Ada.usda, avatars/Pia/Pia.usda)
        found = [sub / f"{sub.name}{suffix}" for sub in entries if sub.is_dir() for suffix in _STAGE_SUFFIXES
                 if is_root(sub / f"{sub.name}{suffix}")]
    return found


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a stage or raise :class:`InputError` naming the file.

    A stage that may hold crate data is read in a child process first
    (:func:`~fiton_usd.usd.probe.probe_stage_file`): a damaged crate file is
    refused in seconds, never left to OpenUSD's reader in this process.
    """
    path = Path(path)
    if path.is_dir():
        found = _root_layers_in(path)
        hint = f", e.g. {', '.join(map(str, found[:3]))}" if found else " (a .usda, .usdc or .usdz file)"
        raise InputError(f"stage {str(path)!r} is a folder; give the stage's root layer{hint}")
    if not path.is_file():
        raise InputError(f"stage {str(path)!r} does not exist")
    from .crate import check_crate_file
    from .probe import probe_stage_file

    check_crate_file(path)
    probe_stage_file(path)
    try:
        stage = Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        try:
            detail = str(exc).strip().splitlines()[-1].rsplit(" : ", 1)[-1].strip("'")
        except UnicodeDecodeError:  # OpenUSD quotes bytes of the damaged file that are not UTF-8
            detail = "not a readable USD layer"
        raise InputError(f"cannot open stage {str(path)!r}: {detail} (is it a USD file?)") from exc
    if stage is None:
        raise InputError(f"cannot open stage {str(path)!r}")
    return stage


def _asset_validator():
    """The ``omni.asset_validator`` module, or None when it is not installed (said once, at info level)."""
    global _missing_said
    root = logging.getLogger()
    guard = logging.NullHandler()
    # importing it calls logging.basicConfig(stream=sys.stdout, level=INFO) unless the root logger has a
    # handler: give it one for the import, so it does not print every library's log on stdout
    root.addHandler(guard)
    try:
        import omni.asset_validator as oav
    except ModuleNotFoundError:
        if not _missing_said:
            log.info("the Omniverse Asset Validator is not installed (pip install 'fiton-usd[%s]'); "
                     "running USD's validators and fiton's rules only", ASSET_VALIDATOR_EXTRA)
            _missing_said = True
        return None
    finally:
        root.removeHandler(guard)
    return oav


def asset_validator_findings(stage: Usd.Stage, *, variants: bool = False) -> list[Finding] | None:
    """The Omniverse Asset Validator's default rules over ``stage`` as findings; None when not installed.

    ``variants`` checks every combination of the stage's variant selections (the
    validator's ``--variants``; a look's 6 clips x 2^3 outfits take about 25 s);
    otherwise the stage as selected. Its failures and errors are ``error``
    findings, its warnings ``warning``, its infos ``info``; the site is the prim
    of the attribute or prim it names (empty for a layer-wide finding).
    """
    oav = _asset_validator()
    if oav is None:
        return None
    severities = {oav.IssueSeverity.ERROR: "error", oav.IssueSeverity.FAILURE: "error",
                  oav.IssueSeverity.WARNING: "warning", oav.IssueSeverity.INFO: "info"}
    results = oav.ValidationEngine(variants=variants).validate(stage)
    findings = []
    for issue in results.issues():
        at = getattr(issue, "at", None)
        path = getattr(at, "path", None) if at is not None else None
        site = str(Sdf.Path(str(path)).GetPrimPath()) if path else ""
        rule = issue.rule.__name__ if issue.rule is not None else "Issue"
        message = f"<{site}>: {issue.message}" if site and f"<{site}>" not in issue.message else issue.message
        findings.append(Finding(rule=ASSET_VALIDATOR_PREFIX + rule, severity=severities.get(issue.severity, "error"),
                                site=site, message=message))
    return findings


def validate_stage(stage: Usd.Stage, *, asset_validator: bool = True, variants: bool = False) -> list[Finding]:
    """Run USD's validators for our asset kinds and fiton's rules over ``stage``.

    With ``asset_validator`` (default) the Omniverse Asset Validator's rules run
    beside them when it is installed (:func:`asset_validator_findings`, every
    variant combination with ``variants``); when it is not, that is logged once.
    Findings are sorted: errors first, then by rule, site and message.
    """
    _register()
    keywords = [*USD_KEYWORDS, FITON_KEYWORD]
    context = UsdValidation.ValidationContext(keywords=keywords)
    findings = []
    for err in context.Validate(stage):
        if err.HasNoError():
            continue
        kind = err.GetType()
        severity = "error" if kind == UsdValidation.ValidationErrorType.Error else (
            "warning" if kind == UsdValidation.ValidationErrorType.Warn else "info")
        validator = err.GetValidator()
        name = validator.GetMetadata().name if validator else err.GetName()
        sites = err.GetSites()
        site = str(sites[0].GetPrim().GetPath()) if sites and sites[0].GetPrim() else ""
        findings.append(Finding(rule=str(name), severity=severity, site=site, message=err.GetMessage()))
    if asset_validator:
        findings += asset_validator_findings(stage, variants=variants) or []
    findings.sort(key=lambda f: (f.severity != "error", f.rule, f.site, f.message))
    return findings
