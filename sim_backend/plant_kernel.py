"""The full plant's innermost loop (sim_backend/plant.py): one function over two flat containers of
floats, the state ``s`` and the constants ``c``, laid out as the offsets below say. Pure, ``math`` only.

Written once for two runtimes: CPython with lists (the fallback, about 25 % slower than the pure-Python
loop it replaced, more on single steps) and numba with float64 arrays (sim_backend/plant_jit.py
compiles it, some 20x faster per step). So it
holds to what both run alike: locals, lists of float tuples, ``math`` functions, no calls but to
inner functions. The two agree to round-off (tests/unit/test_sim_fast_paths.py).

3-D. Every vehicle has a north coordinate x (out of the y-z plane) and north velocity. A vehicle is
flown onboard (the planar attitude loop below; its x stays where the plant put it, beyond its edge's
end) or externally: the caller sets its thrust (N) and unit thrust axis b3 in W (north, y, z) before
each step and holds them over it, and the loop integrates its x, y, z under thrust, cable pull,
gravity and the landing gear's ground contact, with no onboard loop, motor lag or phi of its own
(the caller's rigid body owns its attitude). Each cable segment runs in 3-D from its edge end (north
+-box depth / 2, the contact's y, z) to its vehicle. The box stays planar (y, z, theta): its north
motion and its rotations about y and z are constrained, and the loop reports what the constraint
holds: the cables' net north force on the box and their moments about the axes through its centre of
mass along W y (east) and W z (up), right-handed about each axis as a physical moment.
"""

from __future__ import annotations

import math

# The state: everything one step changes or reads as an input. Flags are 1.0 / 0.0, counts whole.
BOX = 0  # y, z, theta, vy, vz, omega
VEHICLES = 6  # per vehicle, VEHICLE_SIZE floats: y, z, phi, vy, vz, omega, force_N, torque_Nm
VEHICLE_SIZE = 8
T_S = 38
STEPS = 39  # steps taken: the onboard loops' phase
ACC = 40  # box ay, az, alpha, then per vehicle ay, az, alpha: what the next call's first half kick needs
TENSION_N = 55  # per cable
PULL_ANGLE_B_DEG = 57  # per cable
ATTACHED = 59  # per cable
SLIP_T_S = 61  # per cable: when it slipped off, for the caller's event (NaN until then)
WIND_W_N = 63  # y, z
BOX_MASS_KG = 65
ONBOARD = 66  # per vehicle, ONBOARD_SIZE floats at ONBOARD + ONBOARD_SIZE * j, offsets below
ONBOARD_SIZE = 7
HAS_SETPOINT, TILT_SP_RAD, FORCE_SP_N, RATE_INTEGRAL, FORCE_CMD_N, TORQUE_CMD_NM, THRUST_SCALE = range(7)
EXTERNAL = ONBOARD + 4 * ONBOARD_SIZE  # per vehicle, EXTERNAL_SIZE floats at EXTERNAL + EXTERNAL_SIZE * j
EXTERNAL_SIZE = 9
# Flown externally (flag); north and north velocity (every vehicle; fixed for onboard ones); the held
# thrust (N) and unit axis b3 in W; the last step's north acceleration (its y, z ones are in ACC, with
# alpha 0 for an externally flown vehicle) and the ground's normal force on its gear (N).
FLOWN_EXTERNALLY, X_M, VX_MPS, THRUST_N, B3_X, B3_Y, B3_Z, AX_MPS2, GEAR_NORMAL_N = range(9)
# The box's out-of-plane constraint: north force (N), moments about W y and W z (N m) of the latest
# force evaluation, then the max |.| of each so far.
CONSTRAINT = EXTERNAL + 4 * EXTERNAL_SIZE
STATE_SIZE = CONSTRAINT + 6

# The constants: rebuilt from the parameters when one changes.
DT_S, GRAVITY, BOX_INERTIA, GROUND_Z, GROUND_K, GROUND_C, GROUND_MU, CORNER_REACH = range(8)
CORNERS_B = 8  # the box's four cross-section corners in {B}: (y, z) each
CABLES = 16  # per cable, CABLE_SIZE floats: stiffness, damping, rest length of its two free
CABLE_SIZE = 7  # segments, middle and half width of its edge's cone (rad), contact y, z in {B}
VEHICLE_CONSTS = 30  # per vehicle, VEHICLE_CONSTS_SIZE floats: steps between onboard updates, their
VEHICLE_CONSTS_SIZE = 11  # period s, MC_ROLL_P, rate max rad/s, rate P 1/s, rate I 1/s^2, torque max
HALF_DEPTH = VEHICLE_CONSTS + 4 * VEHICLE_CONSTS_SIZE  # N m, mass kg, inertia kg m^2, gear height m, dt / tau
CONSTS_SIZE = HALF_DEPTH + 1  # then the box's half depth (m): its edge ends at north +- this

TAU = math.tau
NO_PULL = (0.0, 0.0, 0.0)


def run(steps, initial, s, c):
    """Advance ``s`` by ``steps`` steps of ``c[DT_S]`` in place (velocity Verlet: kick, drift, forces,
    kick). ``initial`` (with no steps) only evaluates the accelerations of the state as given, which
    the first half kick needs; it also sets the tensions. Returns how many cables slipped off.

    A step is (a) onboard loops when due, half kick, drift, motor lag, then (b) forces, half kick,
    ground friction. The loop runs (a) of the first step, then (b) of each step with (a) of the
    next, then (b) of the last: a vehicle's (b) and next (a) touch only that vehicle, so they share
    one pass. Meanwhile the state lives in locals and one tuple per vehicle (in CPython a local is
    several times cheaper than a list element), written back at the end. Its inner functions only
    spell out fixed-size tuples (numba inlines them; its list comprehensions grow lists).
    """
    sqrt, sin, cos, atan2, remainder, copysign = (
        math.sqrt,
        math.sin,
        math.cos,
        math.atan2,
        math.remainder,
        math.copysign,
    )
    degrees = math.degrees
    dt = c[DT_S]
    half_dt = 0.5 * dt
    y, z, th, vy, vz, om = s[BOX], s[BOX + 1], s[BOX + 2], s[BOX + 3], s[BOX + 4], s[BOX + 5]

    # Fixed-size lists and tuples, spelled out: numba builds those without growing them.
    def vehicle(j):
        b = VEHICLES + VEHICLE_SIZE * j
        return s[b], s[b + 1], s[b + 2], s[b + 3], s[b + 4], s[b + 5], s[b + 6], s[b + 7]

    def acc(j):
        b = ACC + 3 + 3 * j
        return s[b], s[b + 1], s[b + 2]

    def cable(i):  # stiffness, damping, rest length, cone middle and half width, contact y, z
        b = CABLES + CABLE_SIZE * i
        return c[b], c[b + 1], c[b + 2], c[b + 3], c[b + 4], c[b + 5], c[b + 6]

    def corner(q):
        return c[CORNERS_B + 2 * q], c[CORNERS_B + 2 * q + 1]

    def body(j):  # onboard state offset, steps between onboard updates, mass, inertia, gear height, motor lag
        b = VEHICLE_CONSTS + VEHICLE_CONSTS_SIZE * j
        return ONBOARD + ONBOARD_SIZE * j, int(c[b]), c[b + 7], c[b + 8], c[b + 9], c[b + 10]

    def held_thrust(j):  # an externally flown vehicle's thrust N and unit axis b3 in W
        b = EXTERNAL + EXTERNAL_SIZE * j
        return s[b + THRUST_N], s[b + B3_X], s[b + B3_Y], s[b + B3_Z]

    def north(j):
        b = EXTERNAL + EXTERNAL_SIZE * j
        return s[b + X_M], s[b + VX_MPS]

    vehicles = [vehicle(0), vehicle(1), vehicle(2), vehicle(3)]
    vehicle_acc = [acc(0), acc(1), acc(2), acc(3)]
    norths = [north(0), north(1), north(2), north(3)]  # x, vx
    e0, e1, e2, e3 = EXTERNAL, EXTERNAL + EXTERNAL_SIZE, EXTERNAL + 2 * EXTERNAL_SIZE, EXTERNAL + 3 * EXTERNAL_SIZE
    north_acc = [s[e0 + AX_MPS2], s[e1 + AX_MPS2], s[e2 + AX_MPS2], s[e3 + AX_MPS2]]
    gear_normal = [s[e0 + GEAR_NORMAL_N], s[e1 + GEAR_NORMAL_N], s[e2 + GEAR_NORMAL_N], s[e3 + GEAR_NORMAL_N]]
    flown = (
        s[e0 + FLOWN_EXTERNALLY] != 0.0,
        s[e1 + FLOWN_EXTERNALLY] != 0.0,
        s[e2 + FLOWN_EXTERNALLY] != 0.0,
        s[e3 + FLOWN_EXTERNALLY] != 0.0,
    )
    thrusts = (held_thrust(0), held_thrust(1), held_thrust(2), held_thrust(3))
    box_ay, box_az, box_alpha = s[ACC], s[ACC + 1], s[ACC + 2]
    cables = (cable(0), cable(1))
    corners = (corner(0), corner(1), corner(2), corner(3))
    per_vehicle = (body(0), body(1), body(2), body(3))
    attached = [s[ATTACHED] != 0.0, s[ATTACHED + 1] != 0.0]
    tension = [s[TENSION_N], s[TENSION_N + 1]]
    pull_deg = [s[PULL_ANGLE_B_DEG], s[PULL_ANGLE_B_DEG + 1]]
    box_mass, box_inertia, g = s[BOX_MASS_KG], c[BOX_INERTIA], c[GRAVITY]
    ground, kg, cg, mu = c[GROUND_Z], c[GROUND_K], c[GROUND_C], c[GROUND_MU]
    wind_y, wind_z = s[WIND_W_N], s[WIND_W_N + 1]
    reach, hd = c[CORNER_REACH], c[HALF_DEPTH]
    held_x, held_my, held_mz = s[CONSTRAINT], s[CONSTRAINT + 1], s[CONSTRAINT + 2]
    max_x, max_my, max_mz = s[CONSTRAINT + 3], s[CONSTRAINT + 4], s[CONSTRAINT + 5]
    pulls = [NO_PULL, NO_PULL, NO_PULL, NO_PULL]  # cable force on each vehicle (x, y, z), N
    t, k = s[T_S], int(s[STEPS])
    slips = 0
    for n in range(steps + 1):
        finish = n > 0  # (b) of step n
        start = n < steps  # (a) of step n + 1
        forces = finish or initial
        if forces:
            # Cables: one tension-only spring-damper per cable on its total stretch. Robot i's cable
            # runs from its front vehicle i to its back vehicle i + 2 (plant.VEHICLES_OF_ROBOT), via
            # the edge's ends at north +hd (front) and -hd (back).
            c_th, s_th = cos(th), sin(th)
            Fy, Fz = wind_y, wind_z - box_mass * g
            tau = 0.0
            held_x = held_my = held_mz = 0.0
            for j in range(4):
                pulls[j] = NO_PULL
            for i in range(2):
                if not attached[i]:
                    tension[i] = 0.0
                    continue
                k_c, c_c, rest, mid, half, py, pz = cables[i]
                front, back = i, i + 2
                ry, rz = c_th * py - s_th * pz, s_th * py + c_th * pz  # lever arm in {W}
                cy, cz = y + ry, z + rz
                cvy, cvz = vy - om * rz, vz + om * ry
                yF, zF, _, vyF, vzF, _, _, _ = vehicles[front]
                yB, zB, _, vyB, vzB, _, _, _ = vehicles[back]
                xF, vxF = norths[front]
                xB, vxB = norths[back]
                dxF, dyF, dzF = xF - hd, yF - cy, zF - cz
                dxB, dyB, dzB = xB + hd, yB - cy, zB - cz
                segF = sqrt(dyF * dyF + dzF * dzF + dxF * dxF)
                segB = sqrt(dyB * dyB + dzB * dzB + dxB * dxB)
                stretch = segF + segB - rest
                if stretch <= 0.0:
                    tension[i] = 0.0
                    continue
                rate = (dyF * (vyF - cvy) + dzF * (vzF - cvz) + dxF * vxF) / segF + (
                    dyB * (vyB - cvy) + dzB * (vzB - cvz) + dxB * vxB
                ) / segB  # stretch rate, m/s (the box has no north velocity)
                T = k_c * stretch + c_c * rate
                if T <= 0.0:
                    tension[i] = 0.0
                    continue
                tension[i] = T
                tF, tB = T / segF, T / segB
                by, bz = tF * dyF + tB * dyB, tF * dzF + tB * dzB
                # Pull direction in {B}; slip when it leaves the edge's cone.
                ang = atan2(-s_th * by + c_th * bz, c_th * by + s_th * bz)
                pull_deg[i] = degrees(ang)
                if abs(remainder(ang - mid, TAU)) > half:
                    attached[i] = False
                    tension[i] = 0.0
                    s[SLIP_T_S + i] = t
                    slips += 1
                    continue
                pulls[front] = (-tF * dxF, -tF * dyF, -tF * dzF)
                pulls[back] = (-tB * dxB, -tB * dyB, -tB * dzB)
                Fy += by
                Fz += bz
                tau += ry * bz - rz * by
                # What the planar box's constraint takes: the north force and the moments about W y
                # and W z of the two segments' pulls at the edge ends (north +-hd, lever arm ry, rz).
                bx = tF * dxF + tB * dxB
                held_x += bx
                held_my += hd * (tF * dzF - tB * dzB) - rz * bx
                held_mz += ry * bx - hd * (tF * dyF - tB * dyB)
            max_x = max_x if max_x >= abs(held_x) else abs(held_x)
            max_my = max_my if max_my >= abs(held_my) else abs(held_my)
            max_mz = max_mz if max_mz >= abs(held_mz) else abs(held_mz)
            # Ground: penalty contact of the box's four corners, unless no corner can reach it.
            gz = gt = 0.0
            if not z - reach > ground:
                for ky, kz in corners:
                    ry, rz = c_th * ky - s_th * kz, s_th * ky + c_th * kz
                    pen = z + rz - ground
                    if pen >= 0.0:
                        continue
                    normal = -kg * pen - cg * (vz + om * ry)
                    normal = normal if normal > 0.0 else 0.0
                    gz += normal
                    gt += ry * normal
            box_ay, box_az, box_alpha = Fy / box_mass, (Fz + gz) / box_mass, (tau + gt) / box_inertia
            if finish:  # box: half kick; ground friction as a velocity impulse capped by mu N dt
                vy += half_dt * box_ay
                vz += half_dt * box_az
                om += half_dt * box_alpha
                if gz > 0.0:
                    dv = mu * gz * dt / box_mass
                    vy = 0.0 if abs(vy) <= dv else vy - copysign(dv, vy)
        for j in range(4):
            ob, every, mass, inertia, gear_h, lag = per_vehicle[j]
            py, pz, phi, wy, wz, w, F, Q = vehicles[j]
            if flown[j]:
                thrust, b3x, b3y, b3z = thrusts[j]
                # Flown externally: thrust along the caller's b3, 3-D cable pull, gravity, landing gear.
                x, wx = norths[j]
                if forces:
                    fx, fy, fz = pulls[j]
                    ax = (fx + thrust * b3x) / mass
                    ay = (fy + thrust * b3y) / mass
                    az = (fz + thrust * b3z) / mass - g
                    gear = pz - gear_h - ground
                    normal = 0.0
                    if gear < 0.0:
                        normal = -kg * gear - cg * wz
                        normal = normal if normal > 0.0 else 0.0
                        az += normal / mass
                    if not start:
                        vehicle_acc[j] = (ay, az, 0.0)
                        north_acc[j] = ax
                        gear_normal[j] = normal
                    if finish:
                        wx += half_dt * ax
                        wy += half_dt * ay
                        wz += half_dt * az
                        if gear < 0.0:  # Coulomb friction on the horizontal velocity, capped impulse
                            normal = -kg * gear - cg * wz
                            dv = mu * (normal if normal > 0.0 else 0.0) * dt / mass
                            speed = sqrt(wx * wx + wy * wy)
                            if speed <= dv:
                                wx = wy = 0.0
                            else:
                                wx -= dv * wx / speed
                                wy -= dv * wy / speed
                else:
                    ay, az, _ = vehicle_acc[j]
                    ax = north_acc[j]
                if start:
                    wx += half_dt * ax
                    wy += half_dt * ay
                    wz += half_dt * az
                    x += dt * wx
                    py += dt * wy
                    pz += dt * wz
                vehicles[j] = (py, pz, phi, wy, wz, w, thrust, 0.0)
                norths[j] = (x, wx)
                continue
            if forces:
                # Thrust along b3 = [-sin phi, cos phi], cable pull, gravity, landing gear.
                _, fy, fz = pulls[j]
                ay = (fy - sin(phi) * F) / mass
                az = (fz + cos(phi) * F) / mass - g
                alpha = Q / inertia
                gear = pz - gear_h - ground
                on_gear = 0.0
                if gear < 0.0:  # on the ground: penalty normal force, roll damped
                    normal = -kg * gear - cg * wz
                    on_gear = normal if normal > 0.0 else 0.0
                    az += on_gear / mass
                    alpha -= 50.0 * w
                if not start:  # kept for the first half kick of the next call
                    vehicle_acc[j] = (ay, az, alpha)
                    gear_normal[j] = on_gear
                if finish:
                    wy += half_dt * ay
                    wz += half_dt * az
                    w += half_dt * alpha
                    if gear < 0.0:  # Coulomb friction as a capped velocity impulse: exact stiction
                        normal = -kg * gear - cg * wz
                        dv = mu * (normal if normal > 0.0 else 0.0) * dt / mass
                        wy = 0.0 if abs(wy) <= dv else wy - copysign(dv, wy)
            else:
                ay, az, alpha = vehicle_acc[j]
            if start:
                if k % every == 0:
                    # Onboard, PX4-style: attitude P -> rate setpoint (clamped) -> rate PI -> torque.
                    # Each clamp is max(-limit, min(limit, x)) as two conditional expressions (the
                    # same, NaN included, without two builtin calls).
                    if s[ob + HAS_SETPOINT] == 0.0:
                        s[ob + FORCE_CMD_N] = 0.0
                        s[ob + TORQUE_CMD_NM] = 0.0
                    else:
                        b = VEHICLE_CONSTS + VEHICLE_CONSTS_SIZE * j
                        period, roll_p, rate_max = c[b + 1], c[b + 2], c[b + 3]
                        bandwidth, integral_gain, torque_max = c[b + 4], c[b + 5], c[b + 6]
                        rate_sp = roll_p * remainder(s[ob + TILT_SP_RAD] - phi, TAU)
                        rate_sp = rate_sp if rate_sp < rate_max else rate_max
                        rate_sp = rate_sp if rate_sp > -rate_max else -rate_max
                        rate_err = rate_sp - w
                        integral = s[ob + RATE_INTEGRAL] + rate_err * period
                        integral = integral if integral < 0.3 else 0.3
                        integral = integral if integral > -0.3 else -0.3
                        s[ob + RATE_INTEGRAL] = integral
                        torque = inertia * (bandwidth * rate_err + integral_gain * integral)
                        torque = torque if torque < torque_max else torque_max
                        s[ob + TORQUE_CMD_NM] = torque if torque > -torque_max else -torque_max
                        s[ob + FORCE_CMD_N] = s[ob + FORCE_SP_N] * s[ob + THRUST_SCALE]
                wy += half_dt * ay
                wz += half_dt * az
                w += half_dt * alpha
                py += dt * wy
                pz += dt * wz
                phi += dt * w
                F += lag * (s[ob + FORCE_CMD_N] - F)
                Q += lag * (s[ob + TORQUE_CMD_NM] - Q)
                vehicles[j] = (py, pz, phi, wy, wz, w, F, Q)
            elif finish:
                vehicles[j] = (py, pz, phi, wy, wz, w, F, Q)
        if start:
            vy += half_dt * box_ay
            vz += half_dt * box_az
            om += half_dt * box_alpha
            y += dt * vy
            z += dt * vz
            th += dt * om
            t += dt
            k += 1
    s[BOX], s[BOX + 1], s[BOX + 2], s[BOX + 3], s[BOX + 4], s[BOX + 5] = y, z, th, vy, vz, om
    for j in range(4):
        b = VEHICLES + VEHICLE_SIZE * j
        s[b], s[b + 1], s[b + 2], s[b + 3], s[b + 4], s[b + 5], s[b + 6], s[b + 7] = vehicles[j]
        s[ACC + 3 + 3 * j], s[ACC + 4 + 3 * j], s[ACC + 5 + 3 * j] = vehicle_acc[j]
        e = EXTERNAL + EXTERNAL_SIZE * j
        s[e + X_M], s[e + VX_MPS] = norths[j]
        s[e + AX_MPS2], s[e + GEAR_NORMAL_N] = north_acc[j], gear_normal[j]
    s[ACC], s[ACC + 1], s[ACC + 2] = box_ay, box_az, box_alpha
    for i in range(2):
        s[TENSION_N + i], s[PULL_ANGLE_B_DEG + i] = tension[i], pull_deg[i]
        s[ATTACHED + i] = 1.0 if attached[i] else 0.0
    s[CONSTRAINT], s[CONSTRAINT + 1], s[CONSTRAINT + 2] = held_x, held_my, held_mz
    s[CONSTRAINT + 3], s[CONSTRAINT + 4], s[CONSTRAINT + 5] = max_x, max_my, max_mz
    s[T_S], s[STEPS] = t, k
    return slips


def run_on_lists(steps, initial, s, c):
    """``run`` in CPython on lists (the fallback): float64 array elements are numpy scalars, whose
    arithmetic is several times slower than Python floats'. Takes and updates the arrays like ``run``."""
    s_list = s.tolist()
    slips = run(steps, initial, s_list, c.tolist())
    s[:] = s_list
    return slips
