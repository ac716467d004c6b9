/* The adaptive IDA-PBC controller of a generated system as a native slave: the behaviour of
 * fmu_src/generated_slave.py's GeneratedControllerLogic and adaptive_law.GeneratedAdaptive
 * (same checks, same messages), over the generated model_law and the generated adaptive
 * law of each regressor code (model_adaptive, model_increment). Hand-written, no equations. */

/* The law's settings from the parameters (phi, K, theta_hat(0), adaptive, input
 * coordinates); 0, or 1 with the reason in ``why`` (GeneratedAdaptive's checks). */
static int build_law(Instance *c, Model *model, Data *law, char *why)
{
    Data *d = &c->d;
    char t[64];
    if (build_model(c, model, why)) return 1;
    if (N_MEASURED) {
        double coords = d->rv[VR_INPUT_COORDINATES];
        if (coords != 0.0 && coords != 1.0) {
            snprintf(why, MSG, "input_coordinates = %d must be 0 (", (int)coords);
            for (int i = 0; i < N_X; i++) { if (i) append(why, ", "); append(why, INPUT_NAMES[i]); }
            append(why, ") or 1 (");
            for (int i = N_X; i < 2 * N_X; i++) {
                if (i > N_X) append(why, ", ");
                append(why, INPUT_NAMES[i]);
            }
            append(why, ")");
            return 1;
        }
        law->measured = coords == 1.0;
    }
    int phi = (int)d->rv[VR_PHI], known = phi == 0;
    for (int i = 0; i < N_CODES; i++) known |= CODES[i] == phi;
    if (!known) {
        snprintf(why, MSG, "phi = %d is not a regressor code (0 none", phi);
        for (int i = 0; i < N_CODES; i++) { snprintf(t, sizeof t, ", %d", CODES[i]); append(why, t); }
        append(why, ")");
        return 1;
    }
    int adaptive = d->rv[VR_ADAPTIVE] != 0.0;
    double K = d->rv[VR_K], theta0 = d->rv[VR_THETA_HAT_0];
    if (adaptive && phi != 0 && !(K > 0.0)) {
        py_repr(K, t, sizeof t);
        snprintf(why, MSG, "K = %s must be > 0 when adaptation is on", t);
        return 1;
    }
    double lo = d->rv[VR_THETA_MIN], hi = d->rv[VR_THETA_MAX];
    const char *names[4] = {"K", "theta_hat_0", "theta_min", "theta_max"};
    double values[4] = {K, theta0, lo, hi};
    for (int i = 0; i < 4; i++) {
        if (!isfinite(values[i])) {
            py_repr(values[i], t, sizeof t);
            snprintf(why, MSG, "%s = %s must be finite", names[i], t);
            return 1;
        }
    }
    if (!(lo <= theta0 && theta0 <= hi)) {
        char a[64], b[64];
        py_repr(theta0, t, sizeof t);
        py_repr(lo, a, sizeof a);
        py_repr(hi, b, sizeof b);
        snprintf(why, MSG, "theta_hat_0 = %s must lie in [theta_min, theta_max] = [%s, %s]",
                 t, a, b);
        return 1;
    }
    law->theta_min = lo;
    law->theta_max = hi;
    law->phi = phi;
    law->K = K;
    law->adaptive = adaptive && phi != 0;
    law->theta_hat = theta0;
    return 0;
}

/* The selected inputs as (q..., p...). */
static void state_of(Instance *c, const Model *model, int measured, double *x)
{
    double in[N_X];                     /* the measured angles and rates: N_X values */
    if (measured) {
        for (int i = 0; i < N_X; i++) in[i] = c->d.rv[INPUT_VR[N_X + i]];
        model_from_measured(model, in, x);
    } else {
        for (int i = 0; i < N_X; i++) x[i] = c->d.rv[INPUT_VR[i]];
    }
}

/* "[('q1', 0.1), ...]": the selected inputs as Python writes the list. */
static void used_inputs(Instance *c, int measured, char *buf)
{
    int first = measured ? N_X : 0;
    append(buf, "[");
    for (int i = 0; i < N_X; i++) {
        if (i) append(buf, ", ");
        append(buf, "('"); append(buf, INPUT_NAMES[first + i]); append(buf, "', ");
        append_repr(buf, c->d.rv[INPUT_VR[first + i]]); append(buf, ")");
    }
    append(buf, "]");
}

/* (u, u_ida, u_adapt, theta_hat, Hd, yd) of the law at ``time`` and the inputs. */
static void law_outputs(Instance *c, const Model *model, const Data *law, double *out)
{
    double in[1 + N_X + 1], r[5] = {0.0, 0.0, 0.0, 0.0, 0.0};
    in[0] = c->d.time;
    state_of(c, model, law->measured, in + 1);
    if (law->adaptive) {
        in[1 + N_X] = law->theta_hat;
        model_adaptive(model, law->phi, in, r);
    } else {
        double l[3];
        model_law(model, in, l);
        r[0] = l[0] + 0.0; r[1] = l[0]; r[2] = 0.0; r[3] = l[1]; r[4] = l[2];
    }
    out[0] = r[0]; out[1] = r[1]; out[2] = r[2]; out[3] = law->theta_hat;
    out[4] = r[3]; out[5] = r[4];
}

static int logic_outputs(Instance *c, double *out)
{
    Data *d = &c->d;
    if (d->out_valid) { memcpy(out, d->out, sizeof d->out); return 0; }
    Model preview;
    Data settings;
    const Model *model = &d->model;
    const Data *law = d;
    if (!d->built) {
        char why[MSG];
        if (d->refused || build_law(c, &preview, &settings, why)) {
            for (int i = 0; i < N_OUTPUTS; i++) out[i] = 0.0;
            return 1;
        }
        model = &preview;
        law = &settings;
    }
    law_outputs(c, model, law, out);
    double sum = 0.0;
    for (int i = 0; i < N_OUTPUTS; i++) sum += out[i];
    if (!isfinite(sum)) {
        char m[MSG] = "outputs not finite for inputs ";
        used_inputs(c, law->measured, m);
        append(m, "; u = 0 until the inputs are finite again");
        log_error(c, m);
        for (int i = 0; i < N_OUTPUTS; i++) out[i] = 0.0;
    }
    memcpy(d->out, out, sizeof d->out);
    d->out_valid = 1;
    return 0;
}

static int logic_exit_initialization(Instance *c)
{
    char why[MSG];
    Data *d = &c->d;
    if (build_law(c, &d->model, d, why)) return refuse(c, why);
    d->built = 1;
    d->out_valid = 0;
    return ST_OK;
}

static int logic_do_step(Instance *c, double t, double h)
{
    Data *d = &c->d;
    char m[MSG], tt[64];
    if (d->refused) return step_refused(c);
    double in[2 + N_X + 1], sum = 0.0;
    in[0] = t;
    in[1] = h;
    state_of(c, &d->model, d->measured, in + 2);
    for (int i = 0; i < N_X; i++) sum += in[2 + i];
    if (!isfinite(sum)) return refuse_inputs(c, t, d->measured ? N_X : 0, N_X);
    if (d->adaptive) {
        double inc = 0.0;
        in[2 + N_X] = d->K;
        model_increment(&d->model, d->phi, in, &inc);
        double next = d->theta_hat + inc;
        if (!isfinite(next)) {
            py_g(t, 6, tt, sizeof tt);
            snprintf(m, MSG, "theta_hat would overflow at t = %s s for inputs ", tt);
            used_inputs(c, d->measured, m);
            append(m, "; step refused");
            log_error(c, m);
            return ST_ERROR;
        }
        d->theta_hat = next < d->theta_min ? d->theta_min
                       : next > d->theta_max ? d->theta_max : next;    /* projection */
    }
    d->time = t + h;
    d->out_valid = 0;
    return ST_OK;
}

/* The outputs follow the inputs (direct feedthrough). */
static void logic_input_changed(Instance *c) { c->d.out_valid = 0; }
