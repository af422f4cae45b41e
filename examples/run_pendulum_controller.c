/* Runs the C controller generated from examples/inverted_pendulum.json on one input:
 *
 *   icct codegen examples/inverted_pendulum.json --lang c --prefix pendulum -o build/demo
 *   cc -std=c99 -O2 -Ibuild/demo examples/run_pendulum_controller.c build/demo/pendulum.c -lm
 *   ./a.out 0.1 0.05 0 0.5      # cart_position pole_angle cart_velocity pole_angular_velocity
 *
 * Prints the deployed force, the leaf reached and whether the input was in the declared
 * domain (the generated code's status). */
#include <stdio.h>
#include <stdlib.h>
#include "pendulum.h"

int main(int argc, char **argv)
{
    double in[PENDULUM_N_IN], out[PENDULUM_N_OUT];
    int i, status;
    if (argc != PENDULUM_N_IN + 1) {
        fprintf(stderr, "usage: %s cart_position pole_angle cart_velocity pole_angular_velocity\n",
                argv[0]);
        return 2;
    }
    for (i = 0; i < PENDULUM_N_IN; ++i)
        in[i] = strtod(argv[i + 1], NULL);
    status = pendulum_eval(in, out);
    printf("force = %.17g N (leaf %d, %s; IR sha256 %.16s...)\n", out[PENDULUM_OUT_FORCE],
           pendulum_leaf(in), status == 0 ? "in the declared domain" : "OUT OF DOMAIN",
           PENDULUM_IR_SHA256);
    return status == 0 ? 0 : 1;
}
