/* A native slave that does nothing (the bench's native FMI floor): the same variables and
 * calls as the model it is built from, outputs held at zero, steps that only advance time. */
static int logic_outputs(Instance *c, double *out)
{
    (void)c;
    for (int i = 0; i < N_OUTPUTS; i++) out[i] = 0.0;
    return 0;
}

static int logic_exit_initialization(Instance *c) { c->d.built = 1; return ST_OK; }

static int logic_do_step(Instance *c, double t, double h)
{
    c->d.time = t + h;
    return ST_OK;
}

static void logic_input_changed(Instance *c) { (void)c; }
