typedef double ftv4 __attribute__((vector_size(32)));
typedef long long ftv4i __attribute__((vector_size(32)));
#define FTV_ONE ((ftv4i){0x3FF0000000000000LL, 0x3FF0000000000000LL, 0x3FF0000000000000LL, 0x3FF0000000000000LL})
#define FTV_B(m) ((ftv4)((m) & FTV_ONE))
#define FTV_C(c) ((ftv4){c, c, c, c})
#define FTV_MAP(f, x) ((ftv4){f(x[0]), f(x[1]), f(x[2]), f(x[3])})
#define FTV_IN(i, j) (base_arg[i] ? (ftv4){base_arg[i][k * astride[i] + j], base_arg[i][(k + 1) * astride[i] + j], \
    base_arg[i][(k + 2) * astride[i] + j], base_arg[i][(k + 3) * astride[i] + j]} : FTV_C(0.0))
#define FTV_OUT(i, j, x) do { if (base_res[i]) { casadi_real* p_ = base_res[i] + k * rstride[i] + j; \
    p_[0] = x[0]; p_[rstride[i]] = x[1]; p_[2 * rstride[i]] = x[2]; p_[3 * rstride[i]] = x[3]; } } while (0)
#define FTPLAN_V4 1
