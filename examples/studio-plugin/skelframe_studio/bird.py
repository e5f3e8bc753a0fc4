"""Template ``bird``: what a studio adds for its own anatomy.

A bird is built like a biped whose front limbs are wings and whose neck is long. The
template reuses skelframe's template toolkit (``skelframe_plugins.toolkit.anatomy`` and
``skelframe_plugins.toolkit.limbs``): the embedded contour tree, the girdles found on the symmetry
axis (wings at the shoulders ``E``, legs at the pelvis ``B``), centre lines along any path,
and the body's own frame for left and right.
"""
from skelframe.stages import Template
from skelframe_plugins.toolkit.anatomy import SkeletonBuilder, body_frame, toward_surface
from skelframe_plugins.toolkit.body_graph import analyse_graph
from skelframe_plugins.toolkit.limbs import Trunk, add_chain, side_of_pair


class BirdTemplate(Template):
    """Bird: hips, spine, a long neck, head, two wings and two legs."""

    name = "bird"

    def __init__(self, neck_joints=3, back=0.4):
        self.neck_joints = neck_joints
        self.back = back

    def validate(self):
        self._check(isinstance(self.neck_joints, int) and not isinstance(self.neck_joints, bool)
                    and 1 <= self.neck_joints <= 12, "neck_joints", "an integer 1-12")
        self._check(isinstance(self.back, (int, float)) and not isinstance(self.back, bool)
                    and 0 <= self.back <= 1, "back", "a number in [0, 1]")

    @classmethod
    def example_inputs(cls):
        """What the contract checks (``skelframe.testing``) run the template on: the fox.

        ``match`` keeps the template out of ``--template auto`` (score 0), which would
        otherwise send the checks to a radial octopus, where no bird's two girdles are.
        """
        from skelframe.testing import quadruped_inputs

        return quadruped_inputs()

    @classmethod
    def match(cls, mesh, field, graph, skeleton):
        # a studio template may stay out of --template auto and be asked for by name
        return 0.0, {"auto": False}

    def run(self, mesh, field, graph, skeleton):
        body = analyse_graph(mesh, field, graph)
        tr = Trunk(body, "bird")              # one clear error if there are no two girdles
        down = tr.hind[0].points[-1] - tr.hind[0].points[0] + tr.hind[1].points[-1] - tr.hind[1].points[0]
        fr = body_frame(-down, body.pos[tr.E.node] - body.pos[tr.B.node])
        sk = SkeletonBuilder()
        sp = tr.spine
        hips = sk.add("hips", toward_surface(body, sp, 0, fr.up, self.back), None)
        spine = sk.add("spine", sp.at(0.5), hips)
        chest = sk.add("chest", toward_surface(body, sp, len(sp.points) - 1, fr.up, self.back), spine)
        parent = chest
        for k in range(self.neck_joints):
            parent = sk.add(f"neck_{k + 1:02d}", tr.neck.at(0.8 * (k + 1) / (self.neck_joints + 1)), parent)
        sk.add("head", tr.neck.at(0.85), parent)
        for ln, sd in zip(tr.front, side_of_pair(tr.front, body.pos[tr.E.node], fr)):
            add_chain(sk, ln, chest, ["wing_shoulder", "wing_elbow", "wing_wrist", "wing_tip"],
                      [0.0, 0.35, 0.7, 0.97], sd)
        for ln, sd in zip(tr.hind, side_of_pair(tr.hind, body.pos[tr.B.node], fr)):
            add_chain(sk, ln, hips, ["thigh", "shin", "tarsus", "toe"], [0.0, 0.4, 0.75, 0.97], sd)
        return sk.build("bird", {"template": "bird", "frame": {"up": fr.up.tolist(),
                                                               "forward": fr.forward.tolist()}})
