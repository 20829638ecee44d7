"""usdz packaging: the asset with its textures, variant sets kept (ARKit's flattened form on request).

Hair (``BasisCurves``) is kept by the default package, with the ``hair`` variant set: curves are
fine in usdz. ARKit's viewers (Quick Look, RealityKit) draw no curves, so the ARKit package bakes
each ``BasisCurves`` prim of its flattened stage into hair cards (:mod:`fiton_usd.usd.hair_cards`:
a skinned card mesh with a strand-alpha UsdPreviewSurface, its texture packaged) and reports every
prim it baked as an ``info`` finding; the package is then checked by ARKit's rules
(:func:`fiton_usd.usd.arkit.arkit_findings`) as well as the usdz validators.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from pxr import Sdf, Usd, UsdUtils, UsdValidation

from .._atomic import atomic_path, check_output_file
from ..errors import FitonError, InputError
from .outputs import stage_dependencies, usd_write_errors, usdz_kind
from .validate import Finding, check_asset_paths, open_stage

log = logging.getLogger(__name__)

__all__ = ["package_usdz", "usdz_findings"]


def usdz_findings(path: str | Path) -> list[Finding]:
    """USD's usdz validators (``UsdzValidators``) over a package."""
    stage = Usd.Stage.Open(str(path))
    context = UsdValidation.ValidationContext(keywords=["UsdzValidators"])
    out = []
    for err in context.Validate(stage):
        if err.HasNoError():
            continue
        severity = "error" if err.GetType() == UsdValidation.ValidationErrorType.Error else "warning"
        validator = err.GetValidator()
        out.append(Finding(validator.GetMetadata().name if validator else err.GetName(), severity, "",
                           err.GetMessage()))
    return out


def _selection_layer(stage_path: Path, root: str, selections: Mapping[str, str], folder: Path) -> Path:
    """A layer over the asset that selects ``selections`` on ``root`` (for the flattening packager)."""
    target = folder / f"{stage_path.stem}.usda"  # the package's root layer is named after it
    layer = Sdf.Layer.CreateNew(str(target))
    layer.subLayerPaths = [str(stage_path.resolve())]
    source = Sdf.Layer.FindOrOpen(str(stage_path))
    layer.defaultPrim = source.defaultPrim
    layer.customLayerData = source.customLayerData  # fiton's record: the package is known as fiton's
    # the stage metadata is the root layer's: units, and the clips' time codes (Blender sets its frame range from them)
    for key in ("upAxis", "metersPerUnit", "startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond"):
        if key in source.pseudoRoot.ListInfoKeys():
            layer.pseudoRoot.SetInfo(key, source.pseudoRoot.GetInfo(key))
    spec = Sdf.CreatePrimInLayer(layer, root)
    spec.specifier = Sdf.SpecifierOver
    for name, value in selections.items():
        spec.variantSelections[name] = value
    layer.Save()
    return target


def _flatten_with_cards(source: Path, folder: Path) -> tuple[Path, list[Finding]]:
    """``source`` flattened into one ``.usdc`` layer in ``folder``, its hair curves baked into cards.

    Returns the layer and one ``info`` finding per ``BasisCurves`` prim baked (none baked: none).
    """
    from .hair_cards import bake_hair_cards

    folder.mkdir()
    flat = Usd.Stage.Open(str(source)).Flatten()
    stage = Usd.Stage.Open(flat)
    baked = bake_hair_cards(stage, folder / "textures")
    target = folder / f"{source.stem}.usdc"
    flat.Export(str(target))
    findings = [Finding("HairCardsBaked", "info", b.curves,
                        f"<{b.curves}>: ARKit's viewers draw no BasisCurves; its {b.strands} strands are baked "
                        f"into {b.cards} hair cards <{b.mesh}> (texture {b.texture})") for b in baked]
    if baked:
        log.info("--arkit: baked %d BasisCurves prims into hair cards: %s", len(baked),
                 ", ".join(f"<{b.curves}>" for b in baked))
    return target, findings


def package_usdz(stage_path: str | Path, out: str | Path, *, arkit: bool = False,
                 variants: Mapping[str, str] | None = None, force: bool = False) -> list[Finding]:
    """Write ``out`` (.usdz) from ``stage_path``; return the usdz validators' findings.

    The default packager keeps variant sets (outfits, clips). ``arkit`` uses
    ARKit's packager, which flattens the stage: the current selections, or
    ``variants``, are baked in and the variant sets are gone.

    With ``arkit`` every ``BasisCurves`` prim (hair) becomes hair cards, each reported as an
    ``info`` finding (rule ``HairCardsBaked``), and ARKit's rules check the package too.

    ``out`` follows the output policy (:mod:`fiton_usd._atomic`): a package
    fiton wrote is replaced, anything else only with ``force``.

    Raises:
        InputError: the stage does not open, a texture is missing, or a variant
            does not exist (the message lists the valid ones).
        OutputConflictError: ``out`` holds something the policy does not let it replace.
        FitonError: packaging failed; nothing is written.
    """
    from .stage import prepare_stage

    stage_path, out = Path(stage_path), Path(out)
    policy = {"kind": "usdz", "force": force, "flag": "--usdz", "inputs": [stage_path], "recognise": usdz_kind}
    check_output_file(out, **policy)  # a folder there is named as such, before the name's extension
    if out.suffix.lower() != ".usdz":
        raise InputError(f"--usdz {str(out)!r}: the package name must end in .usdz")
    stage = open_stage(stage_path)
    policy["inputs"] = stage_dependencies(stage_path)[0]  # no layer or texture of the asset is replaced
    check_output_file(out, **policy)
    missing = check_asset_paths(stage, None)
    if missing:
        raise InputError(missing[0].GetMessage() + "; fix it before packaging")
    if variants and not arkit:
        raise InputError("--variant selects what --arkit bakes in; the default package keeps every variant")
    if variants:
        prepare_stage(stage_path, variants=variants)  # checks names, listing the valid ones
    with usd_write_errors(out), tempfile.TemporaryDirectory() as scratch, \
            atomic_path(out, suffix=".usdz", **policy) as tmp:
        # packaged under its own name (the packagers make prim paths of it), then moved in atomically
        package = Path(scratch) / "package" / out.name
        package.parent.mkdir()
        baked: list[Finding] = []
        if arkit:
            source = _selection_layer(stage_path, str(stage.GetDefaultPrim().GetPath()), variants or {},
                                      Path(scratch))
            source, baked = _flatten_with_cards(source, Path(scratch) / "flat")
            ok = UsdUtils.CreateNewARKitUsdzPackage(Sdf.AssetPath(str(source)), str(package))
        else:
            ok = UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(stage_path)), str(package))
        if not ok:
            raise FitonError(f"USD could not package {str(stage_path)!r} into {str(out)!r}")
        findings = baked + usdz_findings(package)
        if arkit:
            from .arkit import arkit_findings

            findings += arkit_findings(package)
        shutil.copyfile(package, tmp)
    return findings
