//! A reader over a file's bytes that remembers the furthest byte it was asked for, for the
//! errors of the crates that read LAS and E57, which say what failed but not where.

/// A reader over a file's bytes that remembers the furthest byte it was asked for.
pub(crate) struct Counting<B> {
    inner: std::io::Cursor<B>,
    furthest: Furthest,
}

/// The furthest byte a [`Counting`] reader reached, kept after the reader is handed away.
#[derive(Clone, Default)]
pub(crate) struct Furthest(std::sync::Arc<std::sync::atomic::AtomicU64>);

impl Furthest {
    pub(crate) fn get(&self) -> u64 {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl<B: AsRef<[u8]>> Counting<B> {
    pub(crate) fn new(bytes: B) -> (Counting<B>, Furthest) {
        let furthest = Furthest::default();
        let reader = Counting {
            inner: std::io::Cursor::new(bytes),
            furthest: furthest.clone(),
        };
        (reader, furthest)
    }
}

impl<B: AsRef<[u8]>> std::io::Read for Counting<B> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.furthest
            .0
            .fetch_max(self.inner.position(), std::sync::atomic::Ordering::Relaxed);
        Ok(n)
    }
}

impl<B: AsRef<[u8]>> std::io::Seek for Counting<B> {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(to)
    }
}
