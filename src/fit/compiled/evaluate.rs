//! Evaluating a compiled model: values and derivatives at every sample, a block at a time
//! over the threads, folded into least-squares sums; the staged values checked against the
//! whole program where error flags were raised.

use super::*;

impl Staged {
    /// The compiled program's outputs and the variables staging made, as `.cal`-like text.
    pub fn show(&self) -> String {
        let m = &self.calc.module;
        let mut out = String::new();
        for slot in &m.slots {
            if slot.name.starts_with("stage'")
                && let Some(&d) = slot.defs.last()
            {
                out.push_str(&format!("{} = {};\n", slot.name, m.show(m.def(d).body)));
            }
        }
        for o in &m.outputs {
            out.push_str(&format!("${} = {};\n", o.chan, m.show(o.body)));
        }
        out
    }

    /// How many per-sample columns the staging computed once (0: none, the whole function runs
    /// at every evaluation).
    pub fn staged_columns(&self) -> usize {
        self.staged
    }

    /// What the JIT left to the interpreter, and why.
    pub fn fallbacks(&self) -> &[String] {
        self.code.fallbacks()
    }

    /// The real arguments whose derivatives are compiled (0-based).
    pub fn derivs(&self) -> &[usize] {
        &self.derivs
    }

    /// Runs the compiled function over every sample: `brtd`'s value, its error flag and its
    /// derivatives.
    fn run(&mut self, reals: &[f64]) -> Result<(), Fatal> {
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let calcs = std::iter::once(&mut self.calc)
            .chain(self.forks.iter_mut())
            .collect();
        let n = self.cos_light.len();
        let crew = self.crew.as_ref();
        let rows = run_parallel(&self.code, crew, calcs, &inputs, &mut self.outs, n, None)?;
        self.note_flags(reals, rows, all);
        Ok(())
    }

    /// Notes where the evaluation at `reals` raised error flags (see [`Flagged`]).
    fn note_flags(&mut self, reals: &[f64], rows: Vec<usize>, all: bool) {
        self.flagged = Some(Flagged {
            reals: bits(reals),
            rows,
            all,
        });
    }

    /// The real arguments' columns (uniforms): `reals`; and the uniforms computed from them.
    /// Whether computing those raised an error flag.
    fn set_reals(&mut self, reals: &[f64]) -> Result<bool, Fatal> {
        // A real that is not finite, where a `select` gave way to its channel, is a flag the
        // staged code does not raise (see crate::transform::stage): every sample is checked then.
        let odd = reals.iter().any(|x| !x.is_finite());
        for k in 0..self.nreals {
            self.cols[31 + k][0] = reals.get(k).copied().unwrap_or(0.0);
        }
        if let Some(u) = &mut self.uniform_calc {
            let mut chans = vec![0.0; 31];
            chans.extend((0..self.nreals).map(|k| reals.get(k).copied().unwrap_or(0.0)));
            let mut env = Channels(chans);
            u.thaw();
            u.advance();
            let first = self.cols.len() - u.module.outputs.len();
            let cols = &mut self.cols[first..];
            let flags = u.flags;
            u.chanout(&mut env, &mut |chan, v| {
                if let Some(c) = usize::try_from(chan - 1).ok().and_then(|i| cols.get_mut(i)) {
                    c[0] = v;
                }
            })?;
            return Ok(odd || u.flags != flags);
        }
        Ok(odd)
    }

    /// The grey BSDF rtrace renders at each sample (the BTDF, or the BRDF with the light on
    /// the viewer's side) for the real arguments `reals` (m_brdf.c's
    /// transfunc arithmetic, as [`crate::material::CalModel::bsdf`]), and its derivatives in the
    /// reals (`wanted`, 0-based): exact, through the compiled derivatives of the function.
    pub fn evaluate(&mut self, reals: &[f64], wanted: &[usize]) -> Result<Evaluation, Fatal> {
        let n = self.cos_light.len();
        let mut out = Evaluation {
            values: vec![0.0; n],
            jacobian: vec![vec![0.0; n]; wanted.len()],
        };
        let mut jacobian: Vec<&mut [f64]> = out.jacobian.iter_mut().map(|c| &mut c[..]).collect();
        self.evaluate_into(reals, wanted, &mut out.values, &mut jacobian)?;
        Ok(out)
    }

    /// [`Staged::evaluate`] into the caller's columns: `values` (one per sample) and
    /// `jacobian` (one column per real in `wanted`, each one per sample).
    pub fn evaluate_into(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        values: &mut [f64],
        jacobian: &mut [&mut [f64]],
    ) -> Result<(), Fatal> {
        self.run(reals)?;
        assemble(
            &Transfunc::new(self.kind, reals),
            &self.cos_light,
            &self.outs.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            &self.derivs,
            wanted,
            values,
            jacobian,
        );
        Ok(())
    }

    /// The grey BSDF and its derivatives in the reals `wanted` (as [`Staged::evaluate`]),
    /// a block of [`BLOCK_SAMPLES`] samples at a time, each block handed to `f` (its range of
    /// samples, the values, one column of derivatives per real) while it is still in the
    /// cache: what `f` returns, in block order. The blocks are shared among the threads, and
    /// their order is kept, so that sums over the results do not depend on how many ran.
    pub fn fold_blocks<T: Send>(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        f: &BlockFn<'_, T>,
    ) -> Result<Vec<T>, Fatal> {
        let tf = Transfunc::new(self.kind, reals);
        self.fold_outputs(reals, &mut [], &|range, outs, cos_light, derivs, _| {
            let m = range.len();
            let mut values = vec![0.0; m];
            let mut jac = vec![vec![0.0; m]; wanted.len()];
            let mut j: Vec<&mut [f64]> = jac.iter_mut().map(|c| &mut c[..]).collect();
            assemble(&tf, cos_light, outs, derivs, wanted, &mut values, &mut j);
            f(range, &values, &j)
        })
    }

    /// The least-squares sums of the residuals w_k·(d_k − BSDF_k) ([`Sums`], with their
    /// derivatives in the reals `wanted`), and the BSDF into `values`: `data`, `weights` and
    /// `values` one per sample. The Jacobian is never formed: a block of [`BLOCK_SAMPLES`] samples at
    /// a time, per case of the transfunc arithmetic, the weighted moments of the lobe and its
    /// compiled derivatives, added in block order (so the result does not depend on the
    /// threads), of which JᵀJ and Jᵀr are sums. None where the function has more compiled
    /// derivatives than [`MOMENTS`] takes (then use [`Staged::fold_blocks`]).
    pub fn fold_sums(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        data: &[f64],
        weights: &[f64],
        values: &mut [f64],
    ) -> Result<Option<Sums>, Fatal> {
        let n = self.cos_light.len();
        if self.derivs.len() > MOMENTS || data.len() != n || weights.len() != n || values.len() != n
        {
            return Ok(None);
        }
        let tf = Transfunc::new(self.kind, reals);
        let coef = tf.coefficients(&self.derivs, wanted);
        let behind = self.behind.clone();
        let parts =
            self.fold_outputs(reals, values, &|range, outs, cos_light, derivs, values| {
                let m = range.len();
                let flags = (outs[0], outs[derivs.len() + 1]);
                let dv = &outs[1..=derivs.len()];
                if tf.transmits_behind(behind.get(range.start / BLOCK_SAMPLES) == Some(&true)) {
                    let dw = (&data[range.clone()], &weights[range]);
                    return match derivs.len() {
                        0 => transmission_moments::<2>(&tf, flags, dv, dw, values),
                        1 => transmission_moments::<3>(&tf, flags, dv, dw, values),
                        2 => transmission_moments::<4>(&tf, flags, dv, dw, values),
                        3 => transmission_moments::<5>(&tf, flags, dv, dw, values),
                        _ => transmission_moments::<6>(&tf, flags, dv, dw, values),
                    };
                }
                let (mut case, mut lobe) = (vec![NONE; m], vec![0.0; m]);
                tf.lobes(cos_light, flags, values, &mut case, &mut lobe);
                let block = Block {
                    data: &data[range.clone()],
                    weights: &weights[range],
                    values,
                    case: &case,
                    lobe: &lobe,
                    dv,
                };
                match derivs.len() {
                    0 => block.moments::<2>(),
                    1 => block.moments::<3>(),
                    2 => block.moments::<4>(),
                    3 => block.moments::<5>(),
                    _ => block.moments::<6>(),
                }
            })?;
        // The blocks' moments added in block order (whatever the threads), then JᵀJ and Jᵀr.
        let mut parts = parts.into_iter();
        let Some(mut total) = parts.next() else {
            return Ok(Some(Sums {
                cost: 0.0,
                jtj: vec![0.0; wanted.len() * wanted.len()],
                jtr: vec![0.0; wanted.len()],
            }));
        };
        for p in parts {
            total.add(&p);
        }
        Ok(Some(total.sums(&tf, &coef)))
    }

    /// Runs the compiled function a block of [`BLOCK_SAMPLES`] samples at a time, each block's
    /// outputs (with its range, its samples' cosines and the reals whose derivatives are
    /// compiled) handed to `g` while they are in the cache: what `g` returns, in block order.
    /// `out`: a column of one value per sample (or none, empty), of which `g` gets its block's
    /// part. The threads take the blocks one at a time, the next one free (so that a thread
    /// held up on a busy machine leaves its share to the others).
    fn fold_outputs<T: Send>(
        &mut self,
        reals: &[f64],
        out: &mut [f64],
        g: &OutputsFn<'_, T>,
    ) -> Result<Vec<T>, Fatal> {
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let n = self.cos_light.len();
        let nblocks = n.div_ceil(BLOCK_SAMPLES);
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let mut calcs: Vec<&mut Calc> = std::iter::once(&mut self.calc)
            .chain(self.forks.iter_mut())
            .collect();
        for c in calcs.iter_mut() {
            c.thaw();
        }
        if n < PARALLEL_ROWS {
            calcs.truncate(1);
        }
        let (code, cos_light, derivs) = (&self.code, &self.cos_light, &self.derivs[..]);
        let nout = 2 + derivs.len();
        // Each block's part of `out` (none without it), for the thread that takes the block.
        let parts: Vec<std::sync::Mutex<&mut [f64]>> = if out.len() == n {
            out.chunks_mut(BLOCK_SAMPLES)
                .map(std::sync::Mutex::new)
                .collect()
        } else {
            Vec::new()
        };
        let blocks = Blocks::new(nblocks);
        // Worker w's blocks: each block's index and result, and the rows it flagged; or the
        // block that failed, and why.
        let work = |w: usize, calc: &mut Calc| -> Worked<(usize, T)> {
            let mut flagged = Vec::new();
            let mut outs = vec![vec![0.0; BLOCK_SAMPLES]; nout];
            let mut res = Vec::new();
            let mut last = None;
            while let Some(b) = blocks.take(w, last) {
                last = Some(b);
                let range = b * BLOCK_SAMPLES..((b + 1) * BLOCK_SAMPLES).min(n);
                let m = range.len();
                let ins = rows_of(&inputs, n, &range);
                let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|o| &mut o[..m]).collect();
                run_flagged(code, calc, &ins, &mut o, range.start, &mut flagged)
                    .map_err(|e| (b, e))?;
                let o: Vec<&[f64]> = outs.iter().map(|o| &o[..m]).collect();
                let cl = &cos_light[range.clone()];
                let mut guard = parts.get(b).map(|p| p.lock());
                let mine: &mut [f64] = match guard.as_mut() {
                    Some(Ok(part)) => part,
                    Some(Err(_)) => return Err((b, thread_failed())),
                    None => &mut [],
                };
                res.push((b, g(range, &o, cl, derivs, mine)));
            }
            Ok((res, flagged))
        };
        let worked = on_threads(self.crew.as_ref(), calcs, &|w, calc| Ok(work(w, calc)));
        let mut res: Vec<(usize, T)> = Vec::with_capacity(nblocks);
        let mut rows = Vec::new();
        for (r, flagged) in first_failure(worked)? {
            res.extend(r);
            rows.extend(flagged);
        }
        // In block order, whichever thread took a block.
        res.sort_unstable_by_key(|r| r.0);
        rows.sort_unstable();
        self.note_flags(reals, rows, all);
        Ok(res.into_iter().map(|r| r.1).collect())
    }

    /// The grey BSDF at each sample, without derivatives (the function's value alone, compiled
    /// on first use): for a search that only compares costs.
    pub fn values(&mut self, reals: &[f64]) -> Result<Vec<f64>, Fatal> {
        if self.values.is_none() {
            let mut calc = self.calc.fork();
            calc.detach();
            let primal = calc.module.outputs[0].body;
            calc.clear_outputs();
            calc.set_output(1, primal);
            let opts = BatchOptions {
                errno_column: true,
                uniforms: self.uniforms.clone(),
                ..BatchOptions::default()
            };
            let code =
                Compiled::batch_with(&calc, opts).map_err(|e| Fatal::runtime(e.to_string()))?;
            let forks: Vec<Calc> = if self.cos_light.len() >= PARALLEL_ROWS {
                (1..threads()).map(|_| calc.fork()).collect()
            } else {
                Vec::new()
            };
            let mut calcs = vec![calc];
            calcs.extend(forks);
            self.values = Some((code, calcs));
        }
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let Some((code, calcs)) = &mut self.values else {
            return Ok(Vec::new());
        };
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let mut outs = vec![Vec::new(); 2];
        let n = self.cos_light.len();
        let rows = run_parallel(
            code,
            self.crew.as_ref(),
            calcs.iter_mut().collect(),
            &inputs,
            &mut outs,
            n,
            None,
        )?;
        self.note_flags(reals, rows, all);
        let mut values = vec![0.0; self.cos_light.len()];
        let outs: Vec<&[f64]> = outs.iter().map(Vec::as_slice).collect();
        assemble(
            &Transfunc::new(self.kind, reals),
            &self.cos_light,
            &outs,
            &[],
            &[],
            &mut values,
            &mut [],
        );
        Ok(values)
    }

    /// Whether the staged program gives, for `reals`, the values the model's program as it is
    /// gives (bit for bit, error flags included): staging computes parts of the function where
    /// the program would not (see `transform::stage`). Also false when samples need the whole
    /// program and it cannot be compiled. `geometry`: the samples the model was staged over.
    pub fn check(&mut self, reals: &[f64], geometry: &[Geometry]) -> Result<bool, Fatal> {
        let staged = self.evaluate(reals, &[])?.values;
        self.check_values(reals, &staged, geometry)
    }

    /// Whether the last evaluation, if it was at `reals`, raised no error flag at any sample
    /// (`None` where that is not known: another point was evaluated last, or a sample's
    /// geometry is not finite).
    pub fn clean_at(&self, reals: &[f64]) -> Option<bool> {
        match &self.flagged {
            Some(f) if f.reals == bits(reals) && !f.all && self.finite => {
                Some(f.rows.is_empty() && self.hoist_flags.is_empty())
            }
            _ => None,
        }
    }

    /// [`Staged::check`] with the staged values at `reals` already computed (`staged`).
    ///
    /// Only the samples at which an error flag was raised need the whole program: where
    /// neither the columns computed once nor the last evaluation (if it was at `reals`)
    /// raised one, every operation the program performs is one the staged code performed on
    /// the same operands, without a flag, so the values are the same.
    pub fn check_values(
        &mut self,
        reals: &[f64],
        staged: &[f64],
        geometry: &[Geometry],
    ) -> Result<bool, Fatal> {
        let n = self.cos_light.len();
        if geometry.len() != n || staged.len() != n {
            return Err(Fatal::runtime(format!(
                "radcal: a check over {} samples and {} values of a model staged over {n}",
                geometry.len(),
                staged.len(),
            )));
        }
        // The program reads the samples in its frame, as the columns hold them.
        let framed = in_frame(geometry, &self.xf);
        let geometry = &framed[..];
        // A sample's geometry that is not finite is, like a real, a flag the staged code may
        // not raise (see crate::transform::stage): every sample is checked then.
        let rows: Vec<usize> = match &self.flagged {
            Some(f) if f.reals == bits(reals) && !f.all && self.finite => {
                let mut rows: Vec<usize> =
                    self.hoist_flags.iter().chain(&f.rows).copied().collect();
                rows.sort_unstable();
                rows.dedup();
                rows
            }
            _ => (0..n).collect(),
        };
        if rows.is_empty() {
            return Ok(true);
        }
        self.set_reals(reals)?;
        if self.exact.is_none() {
            let opts = BatchOptions {
                errno_column: true,
                uniforms: self.uniforms[..1].to_vec(),
                reuse_calls: true,
                ..BatchOptions::default()
            };
            let code = Compiled::batch_with(&self.exact_calc, opts);
            self.exact = Some(code);
        }
        let Some(Ok(code)) = &self.exact else {
            return Ok(false);
        };
        let calc = &mut self.exact_calc;
        let inputs: Vec<&[f64]> = self.cols[..31 + self.nreals]
            .iter()
            .map(Vec::as_slice)
            .collect();
        let m = rows.len();
        let (some, some_cos): (Vec<Geometry>, Vec<f64>);
        let (geometry, cos_light) = if m == n {
            (geometry, &self.cos_light[..])
        } else {
            some = rows.iter().map(|&k| geometry[k]).collect();
            some_cos = rows.iter().map(|&k| self.cos_light[k]).collect();
            (&some[..], &some_cos[..])
        };
        let mut outs = vec![Vec::new(); 2];
        let mut forks: Vec<Calc> = if m >= PARALLEL_ROWS {
            (1..threads()).map(|_| calc.fork()).collect()
        } else {
            Vec::new()
        };
        let calcs = std::iter::once(calc).chain(forks.iter_mut()).collect();
        run_parallel(
            code,
            self.crew.as_ref(),
            calcs,
            &inputs,
            &mut outs,
            m,
            Some(geometry),
        )?;
        let mut exact = vec![0.0; m];
        let outs: Vec<&[f64]> = outs.iter().map(Vec::as_slice).collect();
        assemble(
            &Transfunc::new(self.kind, reals),
            cos_light,
            &outs,
            &[],
            &[],
            &mut exact,
            &mut [],
        );
        Ok(rows
            .iter()
            .zip(&exact)
            .all(|(&k, b)| staged[k].to_bits() == b.to_bits()))
    }
}
