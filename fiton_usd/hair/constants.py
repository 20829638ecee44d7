"""The hair's fixed numbers, each with where it comes from (metres unless named otherwise)."""

from __future__ import annotations

#: Roots are placed on body triangles whose three vertices' skin weights agree within this;
#: elsewhere a root sits on a vertex. Linear blend skinning of a barycentric point equals the
#: barycentric point of the skinned corners only when the corners share their weights: the error
#: is about (weight spread) x (triangle size, 1 cm) x (turn, 1 rad), so 1e-5 keeps it below 0.1 µm.
ROOT_WEIGHT_SPREAD = 1e-5

#: Points of a strand (after the root) are kept at least this far outside the body at rest and by
#: :func:`fiton_usd.hair.strands.settle`: thinner than a strand's root width it would show skin through it.
HAIR_CLEARANCE_M = 1.5e-3

#: Step along a guide strand while growing it: 6 mm, a third of the shells' card width, so a strand
#: cannot step over a card.
GROW_STEP_M = 6e-3

#: A guide strand ends once it is this far from every shell point after its lift off the scalp
#: (the shell's far edge): about the width of one card of the MakeHuman shells.
SHELL_REACH_M = 1.6e-2

#: Longest strand, metres (long01 reaches the small of the back, 0.75 m from the crown).
MAX_STRAND_M = 0.95
#: Longest strand per length class, metres: short hair is layered (each strand covers the patch
#: below its root), not laid from the crown to the nape; long hair falls from the crown.
MAX_STRAND_BY_LENGTH_M = {"cropped": 0.03, "short": 0.09, "ears": 0.13, "chin": 0.26, "shoulders": 0.5,
                          "long": MAX_STRAND_M}

#: Control points per strand after resampling (cubic B-spline: 4 is the least; more bends better).
HEAD_HAIR_POINTS = 12
BROW_POINTS = 4
LASH_POINTS = 4

#: Strands of one style at ``density = 1``: guides, and children per guide. 1,200 guides x 11 children:
#: about 14k strands, below the issue's 2x-bald render budget on the 2-core machines (measured by the
#: render engineer, see README) and dense enough for a 1024 px head close-up.
GUIDE_COUNT = 1200
CHILDREN_PER_GUIDE = 11
BROW_STRANDS = 500
LASH_STRANDS = 240

#: Strand widths, metres: a real hair is 0.05-0.1 mm; a rendered strand stands for a few (the children
#: are a thinned set), so roots are 0.25 mm and tips a fifth of that.
ROOT_WIDTH_M = 2.5e-4
TIP_WIDTH_FRACTION = 0.2
BROW_ROOT_WIDTH_M = 1.2e-4
LASH_ROOT_WIDTH_M = 1.0e-4

#: Tips are lighter than roots by this fraction of the distance to white (sun-bleached ends):
#: a subtle root-to-tip gradient for displayColor and the BSDF's melanin.
TIP_LIGHTENING = 0.18

#: Strand points lower than the neck joint blend, over this height (metres), from their root's weights to the
#: weights of the skin they hang over (:func:`fiton_usd.hair.settle.follow_weights`): 6 cm, the nape to the
#: shoulders' line (neck_01 is 1.48 m, the clavicles 1.40 m high on the default body).
NAPE_BLEND_M = 0.06

#: MakeHuman's hm08 rest pose: landmark heights of the base mesh (metres above the floor,
#: measured on ``base.obj`` by tools/derive_hair.py), used to class the shells' length.
HM08_EAR_BOTTOM_Y = 1.50
HM08_CHIN_Y = 1.44
HM08_SHOULDER_Y = 1.39

#: The strand density avatars' hairstyles are grown with (brows and lashes at 1): a 512² 64 spp
#: frame with hair stays within 2× the bald frame's time (tools/bench_render.py, bob01: 2.18× at
#: density 1, 1.93× at 0.5).
AVATAR_DENSITY = 0.5

# ------------------------------------------------------------------------------------------- cards
#: A card's width over the median distance between neighbouring guide roots: wider than the spacing,
#: so neighbouring cards overlap and no scalp shows between them (a guide stands for its children,
#: which lie up to about one spacing from it).
CARD_WIDTH_PER_SPACING = 1.8
#: Card widths are kept within these, metres: 1 mm (a brow hair's card) to 2.5 cm (the MakeHuman
#: shells' widest cards, about 2 cm, see GROW_STEP_M).
CARD_MIN_WIDTH_M = 1.0e-3
CARD_MAX_WIDTH_M = 2.5e-2
#: A card narrows to this fraction of its width at the tip (a lock of hair gathers towards its end).
CARD_TIP_WIDTH_FRACTION = 0.7
#: A card's root edge is this fraction of its width, widening to the full width at its next row (a lock
#: springs from a smaller patch of scalp): the edge's ends stay within CARD_ROOT_TOLERANCE_M of a curved scalp.
CARD_ROOT_WIDTH_FRACTION = 0.5
#: Below this, ``|tangent x root normal|`` gives no card direction (a strand leaving the scalp
#: along its normal); the card takes the direction of its nearest point that has one.
CARD_DEGENERATE_SINE = 0.2
#: The strand-alpha texture: pixels (width x height; strands run down the height, root at the top),
#: and how many strand patterns it holds side by side (cards pick one, so neighbours differ).
CARD_TEXTURE_WIDTH = 256
CARD_TEXTURE_HEIGHT = 512
CARD_TEXTURE_PATTERNS = 4
#: Strands drawn across one pattern (one card): "a few strands wide" in geometry, many in the texture.
CARD_TEXTURE_STRANDS = 28
#: Drawn strand widths, texture pixels, at the root and at the tip (a 64-pixel pattern over a 1-2 cm
#: card: about 0.5 mm at the root, a few strands' width).
CARD_STRAND_ROOT_PX = 2.4
CARD_STRAND_TIP_PX = 0.7
#: The last fraction of a drawn strand fades out (alpha to 0): tips without a hard end.
CARD_TIP_FADE = 0.2
#: USD ``opacityThreshold`` of the cards' UsdPreviewSurface: texels more opaque than this are drawn,
#: the rest cut out (ARKit's viewers sort no transparent layers; a cutout needs no sorting).
CARD_OPACITY_THRESHOLD = 0.35
#: Every card's root edge lies on the scalp within this, metres: its ends sit in the scalp's tangent
#: plane, which leaves a curved head by ``(e/2)^2 / (2 R)`` for an edge ``e``: 0.4 mm for the widest
#: root edge (1.25 cm) where the skull curves with a 5 cm radius.
CARD_ROOT_TOLERANCE_M = 1.0e-3

# ------------------------------------------------------------------------------------------- clips
#: A strand point this near the skin (metres) takes the skin's weights at its closest point (it rests on
#: the body and moves with it, as a garment does); farther out the root's weights take over, wholly at
#: FOLLOW_CONTACT_M + FOLLOW_FADE_M (see :mod:`fiton_usd.hair.settle`). 2 cm holds the few layers of hair
#: lying on the shoulders and back (children spread up to 6 mm around their guides, guides 1.5 mm off).
FOLLOW_CONTACT_M = 0.02
FOLLOW_FADE_M = 0.03
#: The joint whose rest height is the nape's: strand points lower than it by NAPE_BLEND_M hang onto the body.
NAPE_JOINT = "neck_01"
#: The joints hair takes from the skin it lies on (open-body's spine, neck, head and shoulders): hair lying
#: on an arm stays with the shoulders (it would rise with the arm in ``arms_raise``).
FOLLOW_JOINTS = ("pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r", "neck_01", "head")
#: Passes of neighbour averaging of the weights along a strand: a strand bends over a few control points
#: (5-8 cm on a long strand), not at one.
FOLLOW_SMOOTHING_PASSES = 2
#: Sweeps of :func:`fiton_usd.hair.settle.settle_clips` over the clip frames (a move made for one frame is
#: checked again in every other frame in the next sweep).
SETTLE_PASSES = 3
#: Frames of each clip the settle looks at (hair.settle.key_frames: evenly spaced and the clip's extreme):
#: the clips are smooth swings, and all 118 frames of an avatar's clips cost the build 15-19 s
#: (bob01, long01, a loaded 2-core machine); tools/eval_hair_clips.py checks every frame. With 8 a
#: long style entered the back between them in neck_bend (long01 2,139 points, 7.4 mm; braid01 486);
#: with 16, 7 and 12 points, 4.4 and 2.4 mm.
SETTLE_FRAMES_PER_CLIP = 16
