"""The seven-span bridge of Zhang et al. (2011), Sect. 6, written in openseespy.

The same mesh, sections, masses and fixities as tbsym's built-in bridge (docs/model.md §4): a
continuous box-girder deck of 40 + 5 × 64 + 40 m in 100 elements of 4 m, six piers of 16 m in
four elements each, rigidly joined to the deck, fixed at their bases; the left deck end
restrained in ux, uy, uz, rx, the right end in uy, uz, rx. Consistent masses. SI units, tbsym's
frame: x along the deck, y lateral, z down (the pier bases are at z = +16 m).

tbsym runs this file (``[bridge] opensees = "paper_bridge.py"``) and reads ``deck_line`` and
``foundations`` below; run alone (``python paper_bridge.py``) it prints the first frequencies.
"""

import math

import openseespy.opensees as ops

SPANS = [40.0, 64.0, 64.0, 64.0, 64.0, 64.0, 40.0]  # m
DECK_ELEMENTS, PIER_ELEMENTS, PIER_HEIGHT = 100, 4, 16.0  # –, –, m
E, NU, RHO = 2.5e10, 0.2, 2500.0  # Pa, –, kg/m³
G = E / (2.0 * (1.0 + NU))
# deck: A (m²), I for vertical bending, I for lateral bending, J (m⁴)
DECK_A, DECK_I_VERTICAL, DECK_I_LATERAL, DECK_J = 12.83, 19.2, 134.0, 51.9
# pier: A (m²), I for longitudinal sway, I for lateral sway, J (m⁴)
PIER_A, PIER_I_LONGITUDINAL, PIER_I_LATERAL, PIER_J = 6.2, 2.4, 28.7, 10.17

ops.wipe()
ops.model("basic", "-ndm", 3, "-ndf", 6)

length = sum(SPANS)
h = length / DECK_ELEMENTS
deck_line = list(range(1, DECK_ELEMENTS + 2))
for i, tag in enumerate(deck_line):
    ops.node(tag, i * h, 0.0, 0.0)

# Deck: local y = global y, local z = global z (vecxz), so Iz bends laterally and Iy vertically.
ops.geomTransf("Linear", 1, 0.0, 0.0, 1.0)
# Piers run down (+z) from the deck; vecxz = −x puts local y along global y, so Iz is lateral sway.
ops.geomTransf("Linear", 2, -1.0, 0.0, 0.0)
for e in range(DECK_ELEMENTS):
    ops.element("elasticBeamColumn", e + 1, deck_line[e], deck_line[e + 1], DECK_A, E, G, DECK_J,
                DECK_I_VERTICAL, DECK_I_LATERAL, 1, "-mass", RHO * DECK_A, "-cMass")

foundations = [deck_line[0]]
joints = [sum(SPANS[: k + 1]) for k in range(len(SPANS) - 1)]
element = DECK_ELEMENTS
for p, x in enumerate(joints):
    top = deck_line[round(x / h)]
    chain = [top]
    for k in range(1, PIER_ELEMENTS + 1):
        tag = 1000 * (p + 1) + k
        ops.node(tag, x, 0.0, k * PIER_HEIGHT / PIER_ELEMENTS)
        chain.append(tag)
    for a, b in zip(chain[:-1], chain[1:]):
        element += 1
        ops.element("elasticBeamColumn", element, a, b, PIER_A, E, G, PIER_J,
                    PIER_I_LONGITUDINAL, PIER_I_LATERAL, 2, "-mass", RHO * PIER_A, "-cMass")
    ops.fix(chain[-1], 1, 1, 1, 1, 1, 1)
    foundations.append(chain[-1])
foundations.append(deck_line[-1])

ops.fix(deck_line[0], 1, 1, 1, 1, 0, 0)
ops.fix(deck_line[-1], 0, 1, 1, 1, 0, 0)

if __name__ == "__main__" and not globals().get("__tbsym__"):
    for number, value in enumerate(ops.eigen("-fullGenLapack", 10), start=1):
        print(f"{number:>3}  {math.sqrt(value):10.4f} rad/s  {math.sqrt(value) / (2 * math.pi):8.4f} Hz")
