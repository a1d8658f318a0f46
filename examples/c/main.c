/* main.c: the exported relative-speed feedback in a motor controller's 1 ms task.
 *
 * The gain f damps the driveline's shuffle mode (the paper's Eqs. 31-36). Export it with the
 * prefix this file uses, then build and run:
 *
 *   hevopt solve problems/paper-gain-tuning.toml
 *   hevopt export c results/paper-gain-tuning/gains.json --out gen --prefix drive_ctrl
 *   cc -std=c99 -Wall -Wextra -Werror -pedantic -Igen examples/c/main.c gen/drive_ctrl.c -o damping
 *   python examples/c/samples.py results/paper-gain-tuning/gains.json > samples.txt
 *   ./damping < samples.txt
 *
 * Each sample of the task, from sensors to motor commands:
 *
 *   1. The controller's input is w_rel = w_d - w_b (rad/s): the differential's speed minus the
 *      body's, both at the differential (gains.json, controller.inputs). The resolvers give the
 *      two motor (sun gear) speeds; the gear set's kinematics (Eq. 14) give the ring's speed,
 *        w_ring = ((1 - i02) w_mg1 - (1 - i01) w_mg2) / (i01 - i02),
 *      and the differential turns at w_d = w_ring / eta. The driven wheels' speed (the ABS
 *      sensor, rad/s) stands for the body's, w_b = v / r_w (it differs by the tyres' twist
 *      rate, which is what the feedback damps together with the half-shafts').
 *   2. drive_ctrl_step() turns w_rel into the torque at the differential, u[0] = T_fb (N m),
 *      and its split into motor torque corrections, motor_nm[0..1] = dT_MG1, dT_MG2 (N m).
 *      The period of computation delay the gain was tuned with is in the controller's state:
 *      apply this sample's result at once.
 *   3. drive_ctrl_ripple_compensation() gives the motor torques that cancel an engine torque
 *      ripple dT_E at the carrier (Eqs. 19-20); dT_E comes from your engine model at the
 *      measured crank angle (0 without compensation).
 *   4. The motor commands are the torque references of the torque split (Eqs. 17-18) plus the
 *      compensation plus the corrections, clipped by drive_ctrl_saturate() to the motors'
 *      peak torques. (Your motor controller still applies its rate, power and speed limits.)
 *
 * Gear ratios: the C export carries the controller, not the gear set, so they are here, for
 * the reference vehicle (Z_R/Z_S1/Z_S2 = 78/26/34, counter gear 65/53, final drive 73/21);
 * for your vehicle take gains.json's actuation.i01, actuation.i02 and actuation.eta.
 * The motor speeds are the suns' (MG1 on sun 1, MG2 on sun 2, no gear between).
 *
 * Input, one sample a line, SI units:  w_mg1 w_mg2 w_wheel T_mg1_ref T_mg2_ref dT_E
 * Output, one line a sample:           w_rel T_fb dT_MG1 dT_MG2 T_MG1_cmd T_MG2_cmd
 * after a first line "ratios i01 i02 eta".
 */
#include <stdio.h>

#include "drive_ctrl.h"

#if DRIVE_CTRL_NY != 1 || DRIVE_CTRL_NU != 1 || DRIVE_CTRL_NM != 2
#error "this example runs the relative-speed feedback: one input (w_rel), one output, two motors"
#endif

#define I01 (78.0 / 26.0)          /* w_S1 / w_R with the carrier held: +Z_R / Z_S1 (MG1's sun) */
#define I02 (-78.0 / 34.0)         /* w_S2 / w_R with the carrier held: -Z_R / Z_S2 (MG2's sun) */
#define ETA (1.2264151 * 3.4761905) /* ring -> differential: counter gear x final drive, as the
                                      vehicle file gives them (65/53 and 73/21 rounded) */

/* The controller's input from the sensors (step 1). */
static double relative_speed(double w_mg1, double w_mg2, double w_wheel)
{
    double w_ring = ((1.0 - I02) * w_mg1 - (1.0 - I01) * w_mg2) / (I01 - I02);
    double w_d = w_ring / ETA;
    return w_d - w_wheel;
}

int main(void)
{
    drive_ctrl_state state;
    double w_mg1, w_mg2, w_wheel, ref[2], dT_E;
    double y[DRIVE_CTRL_NY], u[DRIVE_CTRL_NU], fb[DRIVE_CTRL_NM], comp[2], cmd[DRIVE_CTRL_NM];
    int m;

    drive_ctrl_init(&state); /* once, before the first sample */
    printf("ratios %.17g %.17g %.17g\n", I01, I02, ETA);
    while (scanf("%lf %lf %lf %lf %lf %lf", &w_mg1, &w_mg2, &w_wheel, &ref[0], &ref[1], &dT_E)
           == 6) {
        y[0] = relative_speed(w_mg1, w_mg2, w_wheel);        /* 1. sensors -> input */
        drive_ctrl_step(&state, y, u, fb);                   /* 2. feedback */
        drive_ctrl_ripple_compensation(dT_E, comp);          /* 3. ripple compensation */
        for (m = 0; m < DRIVE_CTRL_NM; ++m) {
            cmd[m] = ref[m] + comp[m] + fb[m];               /* 4. onto the references */
        }
        drive_ctrl_saturate(cmd);                            /*    and within peak torque */
        printf("%.17g %.17g %.17g %.17g %.17g %.17g\n", y[0], u[0], fb[0], fb[1], cmd[0], cmd[1]);
    }
    return 0;
}
