// Special functions the Dirichlet code needs that the C++ standard library
// lacks (std::lgamma exists; digamma does not).
#ifndef RUBI_MODELS_COMMON_SPECIAL_FUNCTIONS_H_
#define RUBI_MODELS_COMMON_SPECIAL_FUNCTIONS_H_

namespace rubi {

// psi(x) = d/dx log Gamma(x) for x > 0, accurate to ~1e-12. NaN for x <= 0.
double Digamma(double x);

}  // namespace rubi

#endif  // RUBI_MODELS_COMMON_SPECIAL_FUNCTIONS_H_
