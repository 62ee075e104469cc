//! Buffers of the list build, sized to what they hold and filled in
//! parallel.

use rayon::prelude::*;

/// Empties `v` and gives it room for `len` elements and at most an eighth
/// more: a rebuild's list is a little longer or shorter than the last one,
/// and `Vec`'s amortised growth would double the buffer on the first entry
/// beyond its capacity (the list's buffers are most of the engine's memory
/// after the particles' state: up to 30 bytes a particle more at N =
/// 262144). A new buffer is allocated only after the old one is freed.
pub(super) fn fit<T>(v: &mut Vec<T>, len: usize) {
    v.clear();
    if v.capacity() < len || v.capacity() - len > len / 8 {
        *v = Vec::new();
        v.reserve_exact(len);
    }
}

/// `v` with `len` elements (their values unspecified: every caller
/// overwrites them) and, as [`fit`], room for at most an eighth more.
pub(crate) fn fit_len<T: Copy + Default>(v: &mut Vec<T>, len: usize) {
    if v.capacity() < len || v.capacity() - len > len / 8 {
        *v = Vec::new();
        v.reserve_exact(len);
    }
    v.resize(len, T::default());
}

/// Joins `parts` in order into `all` (in parallel: each part is copied
/// into its own place), with `start[k]` the offset of part k and a final
/// entry for the end.
pub(super) fn concat<'a, T: Copy + Send + Sync + 'a>(
    parts: impl Iterator<Item = &'a [T]>,
    all: &mut Vec<T>,
    start: &mut Vec<u32>,
) {
    let t = std::time::Instant::now();
    let parts: Vec<&[T]> = parts.collect();
    start.clear();
    start.push(0);
    for p in &parts {
        start.push(start[start.len() - 1] + p.len() as u32);
    }
    let total = start[start.len() - 1] as usize;
    fit(all, total);
    let mut dst = Vec::with_capacity(parts.len());
    let mut rest = &mut all.spare_capacity_mut()[..total];
    for p in &parts {
        let (a, r) = rest.split_at_mut(p.len());
        dst.push(a);
        rest = r;
    }
    crate::profile::add_serial(t);
    dst.into_par_iter().zip(parts).for_each(|(d, p)| {
        for (d, &v) in d.iter_mut().zip(p) {
            d.write(v);
        }
    });
    // SAFETY: the capacity was reserved and all `total` elements were
    // initialised above (the parts tile 0..total).
    unsafe { all.set_len(total) };
}
