/* Data of the generated model 'double_pendulum', written by symflex generate. */
#ifndef DOUBLE_PENDULUM_DATA_H
#define DOUBLE_PENDULUM_DATA_H

#define DOUBLE_PENDULUM_NY 5
#define DOUBLE_PENDULUM_NG 0
#define DOUBLE_PENDULUM_NP 26
#define DOUBLE_PENDULUM_NU 0

/* Default parameter values p, in the order of the input p. */
static const double double_pendulum_p_default[26] = {
       -9.8100000000000005, /* gravity_y */
        2.7000000000000002, /* link1_m */
        1.3499999999999999, /* link1_F_0_0 */
      -0.60853983470021156, /* link1_F_1_1 */
       0.32835345640003638, /* link1_F_1_2 */
      -0.22760733020639212, /* link1_F_1_3 */
       0.89999999999999991, /* link1_P_00_0_0 */
       0.99999999999999989, /* link1_P_11_1_1 */
                         1, /* link1_P_11_2_2 */
        1.0000000000000004, /* link1_P_11_3_3 */
        4402.2419913169733, /* link1_K_0_0 */
        46231.248849200601, /* link1_K_1_1 */
        201251.52253664602, /* link1_K_2_2 */
       -3.2865555974413256, /* link1_A_Psi_2_0 */
        6.0909972501199459, /* link1_A_Psi_2_1 */
       -8.7870632206195616, /* link1_A_Psi_2_2 */
                         1, /* link1_B_c_0_0 */
        1.2171612389003696, /* link1_B_Phi_1_0 */
        1.2171612389003692, /* link1_B_Phi_1_1 */
        1.2171612389003688, /* link1_B_Phi_1_2 */
        4.7830231479229894, /* link1_B_Psi_2_0 */
        8.6036174062858706, /* link1_B_Psi_2_1 */
        12.427430652682526, /* link1_B_Psi_2_2 */
                         1, /* link2_m */
                       0.5, /* link2_F_0_0 */
       0.33329999999999999, /* link2_P_00_0_0 */
};

/* Index of each parameter in p, by name. */
#define DOUBLE_PENDULUM_P_GRAVITY_Y 0
#define DOUBLE_PENDULUM_P_LINK1_M 1
#define DOUBLE_PENDULUM_P_LINK1_F_0_0 2
#define DOUBLE_PENDULUM_P_LINK1_F_1_1 3
#define DOUBLE_PENDULUM_P_LINK1_F_1_2 4
#define DOUBLE_PENDULUM_P_LINK1_F_1_3 5
#define DOUBLE_PENDULUM_P_LINK1_P_00_0_0 6
#define DOUBLE_PENDULUM_P_LINK1_P_11_1_1 7
#define DOUBLE_PENDULUM_P_LINK1_P_11_2_2 8
#define DOUBLE_PENDULUM_P_LINK1_P_11_3_3 9
#define DOUBLE_PENDULUM_P_LINK1_K_0_0 10
#define DOUBLE_PENDULUM_P_LINK1_K_1_1 11
#define DOUBLE_PENDULUM_P_LINK1_K_2_2 12
#define DOUBLE_PENDULUM_P_LINK1_A_PSI_2_0 13
#define DOUBLE_PENDULUM_P_LINK1_A_PSI_2_1 14
#define DOUBLE_PENDULUM_P_LINK1_A_PSI_2_2 15
#define DOUBLE_PENDULUM_P_LINK1_B_C_0_0 16
#define DOUBLE_PENDULUM_P_LINK1_B_PHI_1_0 17
#define DOUBLE_PENDULUM_P_LINK1_B_PHI_1_1 18
#define DOUBLE_PENDULUM_P_LINK1_B_PHI_1_2 19
#define DOUBLE_PENDULUM_P_LINK1_B_PSI_2_0 20
#define DOUBLE_PENDULUM_P_LINK1_B_PSI_2_1 21
#define DOUBLE_PENDULUM_P_LINK1_B_PSI_2_2 22
#define DOUBLE_PENDULUM_P_LINK2_M 23
#define DOUBLE_PENDULUM_P_LINK2_F_0_0 24
#define DOUBLE_PENDULUM_P_LINK2_P_00_0_0 25

/* Names of the parameters p, in order. */
static const char* const double_pendulum_parameter_names[26] = {
  "gravity_y",
  "link1_m",
  "link1_F_0_0",
  "link1_F_1_1",
  "link1_F_1_2",
  "link1_F_1_3",
  "link1_P_00_0_0",
  "link1_P_11_1_1",
  "link1_P_11_2_2",
  "link1_P_11_3_3",
  "link1_K_0_0",
  "link1_K_1_1",
  "link1_K_2_2",
  "link1_A_Psi_2_0",
  "link1_A_Psi_2_1",
  "link1_A_Psi_2_2",
  "link1_B_c_0_0",
  "link1_B_Phi_1_0",
  "link1_B_Phi_1_1",
  "link1_B_Phi_1_2",
  "link1_B_Psi_2_0",
  "link1_B_Psi_2_1",
  "link1_B_Psi_2_2",
  "link2_m",
  "link2_F_0_0",
  "link2_P_00_0_0",
};

/* Names of the coordinates y (and speeds yd), in order. */
static const char* const double_pendulum_coordinate_names[5] = {
  "shoulder.rz",
  "elbow.rz",
  "link1.eta1",
  "link1.eta2",
  "link1.eta3",
};

/* Inputs u: names, units and start values (held by symflex simulate), in order. */
static const char* const double_pendulum_input_names[1] = {
  "",
};
static const char* const double_pendulum_input_units[1] = {
  "",
};
static const double double_pendulum_u_start[1] = {
  0.0,
};

#endif /* DOUBLE_PENDULUM_DATA_H */
