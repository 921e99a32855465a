/* Data of the generated model 'slider_crank', written by symflex generate. */
#ifndef SLIDER_CRANK_DATA_H
#define SLIDER_CRANK_DATA_H

#define SLIDER_CRANK_NY 6
#define SLIDER_CRANK_NG 3
#define SLIDER_CRANK_NP 27
#define SLIDER_CRANK_NU 0

/* Default parameter values p, in the order of the input p. */
static const double slider_crank_p_default[27] = {
                       150, /* Omega */
      0.036600000000000001, /* crank_m */
                 0.0027816, /* crank_F_0_0 */
    0.00028190159999999997, /* crank_P_00_0_0 */
                     0.152, /* crank_B_c_0_0 */
      0.033000000000000002, /* slider_m */
                    0.0608, /* rod_m */
     0.0092416000000000009, /* rod_F_0_0 */
      -0.22199690025681235, /* rod_F_1_1 */
     -0.073998966752270787, /* rod_F_1_3 */
     0.0018729642666666668, /* rod_P_00_0_0 */
     -0.033743528839035482, /* rod_P_01_0_1 */
     -0.016871764419517741, /* rod_P_01_0_2 */
     -0.011247842946345161, /* rod_P_01_0_3 */
                         1, /* rod_P_11_1_1 */
                         1, /* rod_P_11_2_2 */
        1.0000000000000004, /* rod_P_11_3_3 */
        667207.65810710168, /* rod_K_0_0 */
        10675322.529713627, /* rod_K_1_1 */
         54043820.30667524, /* rod_K_2_2 */
       -59.270623696189794, /* rod_A_Psi_2_0 */
        118.54124739237959, /* rod_A_Psi_2_1 */
        -177.8118710885694, /* rod_A_Psi_2_2 */
       0.30399999999999999, /* rod_B_c_0_0 */
        59.270623696189794, /* rod_B_Psi_2_0 */
        118.54124739237959, /* rod_B_Psi_2_1 */
         177.8118710885694, /* rod_B_Psi_2_2 */
};

/* Index of each parameter in p, by name. */
#define SLIDER_CRANK_P_OMEGA 0
#define SLIDER_CRANK_P_CRANK_M 1
#define SLIDER_CRANK_P_CRANK_F_0_0 2
#define SLIDER_CRANK_P_CRANK_P_00_0_0 3
#define SLIDER_CRANK_P_CRANK_B_C_0_0 4
#define SLIDER_CRANK_P_SLIDER_M 5
#define SLIDER_CRANK_P_ROD_M 6
#define SLIDER_CRANK_P_ROD_F_0_0 7
#define SLIDER_CRANK_P_ROD_F_1_1 8
#define SLIDER_CRANK_P_ROD_F_1_3 9
#define SLIDER_CRANK_P_ROD_P_00_0_0 10
#define SLIDER_CRANK_P_ROD_P_01_0_1 11
#define SLIDER_CRANK_P_ROD_P_01_0_2 12
#define SLIDER_CRANK_P_ROD_P_01_0_3 13
#define SLIDER_CRANK_P_ROD_P_11_1_1 14
#define SLIDER_CRANK_P_ROD_P_11_2_2 15
#define SLIDER_CRANK_P_ROD_P_11_3_3 16
#define SLIDER_CRANK_P_ROD_K_0_0 17
#define SLIDER_CRANK_P_ROD_K_1_1 18
#define SLIDER_CRANK_P_ROD_K_2_2 19
#define SLIDER_CRANK_P_ROD_A_PSI_2_0 20
#define SLIDER_CRANK_P_ROD_A_PSI_2_1 21
#define SLIDER_CRANK_P_ROD_A_PSI_2_2 22
#define SLIDER_CRANK_P_ROD_B_C_0_0 23
#define SLIDER_CRANK_P_ROD_B_PSI_2_0 24
#define SLIDER_CRANK_P_ROD_B_PSI_2_1 25
#define SLIDER_CRANK_P_ROD_B_PSI_2_2 26

/* Names of the parameters p, in order. */
static const char* const slider_crank_parameter_names[27] = {
  "Omega",
  "crank_m",
  "crank_F_0_0",
  "crank_P_00_0_0",
  "crank_B_c_0_0",
  "slider_m",
  "rod_m",
  "rod_F_0_0",
  "rod_F_1_1",
  "rod_F_1_3",
  "rod_P_00_0_0",
  "rod_P_01_0_1",
  "rod_P_01_0_2",
  "rod_P_01_0_3",
  "rod_P_11_1_1",
  "rod_P_11_2_2",
  "rod_P_11_3_3",
  "rod_K_0_0",
  "rod_K_1_1",
  "rod_K_2_2",
  "rod_A_Psi_2_0",
  "rod_A_Psi_2_1",
  "rod_A_Psi_2_2",
  "rod_B_c_0_0",
  "rod_B_Psi_2_0",
  "rod_B_Psi_2_1",
  "rod_B_Psi_2_2",
};

/* Names of the coordinates y (and speeds yd), in order. */
static const char* const slider_crank_coordinate_names[6] = {
  "crank_pin.rz",
  "track.tz",
  "rod_pin.rz",
  "rod.eta1",
  "rod.eta2",
  "rod.eta3",
};

/* Inputs u: names, units and start values (held by symflex simulate), in order. */
static const char* const slider_crank_input_names[1] = {
  "",
};
static const char* const slider_crank_input_units[1] = {
  "",
};
static const double slider_crank_u_start[1] = {
  0.0,
};

#endif /* SLIDER_CRANK_DATA_H */
