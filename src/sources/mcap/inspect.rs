//! `inspect`'s summary of an MCAP recording: every topic with its schema, rate, gaps and role.

use super::*;

/// Summary of one topic for `inspect`.
#[derive(Debug, Clone, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub schema: String,
    pub encoding: String,
    pub messages: u64,
    pub rate_hz: f64,
    /// Largest interval between consecutive messages (s, log time).
    pub max_gap_s: f64,
    /// Messages missing by the topic's median period (log time).
    pub dropped_estimate: usize,
    pub role: Option<String>,
}

/// What `inspect` shows of an MCAP file.
#[derive(Debug, Clone, Serialize)]
pub struct McapInfo {
    pub profile: String,
    pub library: String,
    pub messages: u64,
    pub duration_s: f64,
    pub topics: Vec<TopicSummary>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Joint vector width the default mapping gives (7 per follower arm).
    pub dof: usize,
}

/// Topics, schemas, counts, rates, duration and metadata of an MCAP file.
pub fn info(path: &Path) -> Result<McapInfo> {
    let buf = load(path)?;
    let md = metadata(path, &buf)?;
    let (mut profile, mut library) = (String::new(), String::new());
    if let Ok(mut r) = mcap::read::LinearReader::new(&buf)
        && let Some(Ok(mcap::records::Record::Header(h))) = r.next()
    {
        profile = h.profile;
        library = h.library;
    }
    // per topic: schema name, message encoding, log times
    let mut per: BTreeMap<String, (String, String, Vec<i64>)> = BTreeMap::new();
    let (mut first, mut last, mut total) = (u64::MAX, 0u64, 0u64);
    super::container::check_chunks(path, &buf)?;
    for m in mcap::MessageStream::new(&buf).map_err(|e| mcap_err(path, e))? {
        let m = m.map_err(|e| mcap_err(path, e))?;
        let e = per.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref();
            (
                s.map(|s| s.name.clone()).unwrap_or_default(),
                m.channel.message_encoding.clone(),
                Vec::new(),
            )
        });
        e.2.push(m.log_time as i64);
        first = first.min(m.log_time);
        last = last.max(m.log_time);
        total += 1;
    }
    let opts = McapOptions {
        fps: 50.0,
        max_gap: 0.0,
        topics: BTreeMap::new(),
        cameras: None,
        resize_to: None,
        window: None,
        stamps_only: true,
    };
    let topics: Vec<TopicSummary> = per
        .into_iter()
        .map(|(topic, (schema, encoding, mut t))| {
            t.sort_unstable();
            let st = resample::stamp_stats(&t);
            TopicSummary {
                rate_hz: st.rate_hz,
                max_gap_s: st.max_gap_s,
                dropped_estimate: st.dropped_estimate,
                role: role_of(&topic, &opts).map(|r| r.name()),
                topic,
                schema,
                encoding,
                messages: t.len() as u64,
            }
        })
        .collect();
    let followers = topics
        .iter()
        .filter(|t| {
            t.role
                .as_deref()
                .is_some_and(|r| r.starts_with("follower_"))
        })
        .count();
    Ok(McapInfo {
        profile,
        library,
        messages: total,
        duration_s: if total > 0 {
            (last - first) as f64 * 1e-9
        } else {
            0.0
        },
        topics,
        metadata: md,
        dof: 7 * followers,
    })
}
