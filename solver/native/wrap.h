#include <math.h>
/* x wrapped to [-pi, pi): the operations of robots.base.wrap_angle */
static double ftplan_wrap(double x) { return x - 6.283185307179586 * floor((x + 3.141592653589793) * (0.5 / 3.141592653589793)); }
