//! Nodes, services and typed ports: the only code that talks to iceoryx2's
//! builders. Every tandem process (kernel host link, vision, planner, truth
//! simulation, telemetry viewers, the Python example) opens its channels
//! with the same QoS from [`Channel::qos`].

use super::config::{Channel, IpcConfig};
use super::error::LinkError;
use super::wire::{Wire, WireHeader, WireMessage};
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;

/// What the start-up clean-up of dead nodes found and did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct CleanupReport {
    /// Dead nodes of this instance listed by `Node::list` before this node
    /// was created.
    pub dead_found: u64,
    /// Of those, how many are gone after this node's start-up clean-up.
    pub cleaned: u64,
    /// Dead nodes left or not cleanable (permissions, or another process
    /// cleaning them concurrently).
    pub failed: u64,
}

/// An iceoryx2 node of one tandem process, with its configuration.
pub struct Endpoint {
    node: Node<ipc::Service>,
    config: IpcConfig,
    cleanup: CleanupReport,
}

impl core::fmt::Debug for Endpoint {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Endpoint")
            .field("instance", &self.config.instance())
            .field("cleanup", &self.cleanup)
            .finish()
    }
}

/// The iceoryx2 node name of tandem node `name` in `config`'s instance:
/// `<name>@<instance>`, so that dead nodes can be attributed to an instance.
pub fn node_name(config: &IpcConfig, name: &str) -> String {
    format!("{name}@{}", config.instance())
}

/// Count the dead nodes of `config`'s instance that iceoryx2 knows of.
pub fn count_dead_nodes(config: &IpcConfig) -> u64 {
    let mut dead = 0;
    let suffix = format!("@{}", config.instance());
    let listed = Node::<ipc::Service>::list(config.iceoryx(), |state| {
        if let NodeState::Dead(view) = state {
            let ours = view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str().ends_with(&suffix));
            if ours {
                dead += 1;
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        log::debug!("listing iceoryx2 nodes failed: {e:?}");
    }
    dead
}

impl Endpoint {
    /// Create the node `name` (e.g. `tandem-vision`), first cleaning up the
    /// stale resources of dead nodes (processes that were killed).
    pub fn open(config: &IpcConfig, name: &str) -> Result<Self, LinkError> {
        forward_iceoryx_logs();
        let dead_found = count_dead_nodes(config);
        let full_name = node_name(config, name);
        let node_name = NodeName::new(&full_name).map_err(|e| LinkError::Node {
            detail: format!("node name {name:?}: {e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(config.iceoryx())
            .create::<ipc::Service>()
            .map_err(|e| LinkError::Node {
                detail: format!("creating node {name:?}: {e:?}"),
            })?;
        // iceoryx2 cleans dead nodes when a node is created
        // (`cleanup_dead_nodes_on_creation`); this call makes it explicit,
        // and the second count shows what is left.
        let state = node.try_cleanup_dead_nodes();
        let dead_left = count_dead_nodes(config);
        let cleanup = CleanupReport {
            dead_found,
            cleaned: dead_found.saturating_sub(dead_left),
            failed: state.failed_cleanups.max(dead_left),
        };
        if dead_found > 0 || cleanup.failed > 0 {
            log::info!("{full_name}: found {dead_found} dead iceoryx2 node(s) at start; {} cleaned, {} left", cleanup.cleaned, cleanup.failed);
        }
        Ok(Endpoint {
            node,
            config: config.clone(),
            cleanup,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &IpcConfig {
        &self.config
    }

    /// What the start-up clean-up did.
    pub fn cleanup(&self) -> CleanupReport {
        self.cleanup
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Open (or create) the service of `channel` with tandem's QoS. A service
    /// that exists with other settings is a [`LinkError::QosMismatch`].
    pub fn service<T: WireMessage>(&self, channel: Channel) -> Result<Service<T>, LinkError> {
        let name = self
            .config
            .service_name(channel)
            .map_err(|e| LinkError::Service {
                service: self.config.service_path(channel),
                detail: format!("{e:#}"),
            })?;
        let q = channel.qos();
        let factory = self
            .node
            .service_builder(&name)
            .publish_subscribe::<Wire<T>>()
            .user_header::<WireHeader>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(q.buffer)
            .history_size(q.history)
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(q.max_nodes)
            .open_or_create()
            .map_err(|e| map_open_error(self.config.service_path(channel), e))?;
        Ok(Service {
            factory,
            channel,
            path: self.config.service_path(channel),
        })
    }

    /// A publisher on `channel` (never blocks).
    pub fn sender<T: WireMessage>(&self, channel: Channel) -> Result<Sender<T>, LinkError> {
        self.service::<T>(channel)?.sender()
    }

    /// A subscriber on `channel`.
    pub fn receiver<T: WireMessage>(&self, channel: Channel) -> Result<Receiver<T>, LinkError> {
        self.service::<T>(channel)?.receiver()
    }
}

/// Let iceoryx2 forward its messages at the level `log` is set to (it
/// logs through the `log` crate: feature `log`, design §10).
fn forward_iceoryx_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let level = match log::max_level() {
            log::LevelFilter::Off => LogLevel::Fatal,
            log::LevelFilter::Error => LogLevel::Error,
            log::LevelFilter::Warn => LogLevel::Warn,
            log::LevelFilter::Info => LogLevel::Info,
            log::LevelFilter::Debug => LogLevel::Debug,
            log::LevelFilter::Trace => LogLevel::Trace,
        };
        set_log_level(level);
    });
}

fn map_open_error(service: String, e: PublishSubscribeOpenOrCreateError) -> LinkError {
    use PublishSubscribeOpenError as O;
    let mismatch = |detail: &str| LinkError::QosMismatch {
        service: service.clone(),
        detail: detail.to_owned(),
    };
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(o) => match o {
            O::IncompatibleOverflowBehavior => mismatch(
                "the existing service has safe overflow off; tandem requires safe overflow on so that no publisher can block",
            ),
            O::IncompatibleTypes => mismatch("the existing service carries another payload or user-header type (name, size or alignment differ)"),
            O::IncompatibleMessagingPattern => mismatch("the existing service is not publish-subscribe"),
            O::IncompatibleAttributes => mismatch("the existing service has incompatible attributes"),
            O::DoesNotSupportRequestedMinBufferSize => mismatch("the existing service's subscriber buffer is smaller than tandem's"),
            O::DoesNotSupportRequestedMinHistorySize => mismatch("the existing service's history is smaller than tandem's"),
            O::DoesNotSupportRequestedMinSubscriberBorrowedSamples => mismatch("the existing service allows fewer borrowed samples than tandem's"),
            O::DoesNotSupportRequestedAmountOfPublishers => mismatch("the existing service allows fewer publishers than tandem's"),
            O::DoesNotSupportRequestedAmountOfSubscribers => mismatch("the existing service allows fewer subscribers than tandem's"),
            O::DoesNotSupportRequestedAmountOfNodes => mismatch("the existing service allows fewer nodes than tandem's"),
            other => LinkError::Service { service, detail: format!("opening: {other:?}") },
        },
        other => LinkError::Service { service, detail: format!("opening or creating: {other:?}") },
    }
}

/// An opened service of one channel.
pub struct Service<T: WireMessage> {
    factory: PortFactory<ipc::Service, Wire<T>, WireHeader>,
    channel: Channel,
    path: String,
}

impl<T: WireMessage> Service<T> {
    /// Publishers currently attached (including dead ones not yet cleaned).
    pub fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }
    /// Subscribers currently attached.
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// A publisher that never blocks: `DiscardData` back-pressure on top of
    /// the service's safe overflow.
    pub fn sender(self) -> Result<Sender<T>, LinkError> {
        let publisher = self
            .factory
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| LinkError::Port {
                service: self.path.clone(),
                detail: format!("creating publisher: {e:?}"),
            })?;
        Ok(Sender {
            publisher,
            service: self,
            sent: 0,
            dropped: 0,
        })
    }

    /// A subscriber with the channel's buffer size.
    pub fn receiver(self) -> Result<Receiver<T>, LinkError> {
        let subscriber = self
            .factory
            .subscriber_builder()
            .buffer_size(self.channel.qos().buffer)
            .create()
            .map_err(|e| LinkError::Port {
                service: self.path.clone(),
                detail: format!("creating subscriber: {e:?}"),
            })?;
        Ok(Receiver {
            subscriber,
            service: self,
        })
    }
}

/// The outcome of one [`Sender::send`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    /// Delivered to this many subscribers (0 when nobody listens).
    Delivered(usize),
    /// No sample memory was free; the message was dropped, not queued.
    Dropped,
}

/// A typed publisher.
pub struct Sender<T: WireMessage> {
    publisher: Publisher<ipc::Service, Wire<T>, WireHeader>,
    service: Service<T>,
    sent: u64,
    dropped: u64,
}

impl<T: WireMessage> Sender<T> {
    /// Publish `msg` with the correct header. Never blocks.
    pub fn send(&mut self, msg: &T) -> Result<Sent, LinkError> {
        self.send_with_header(WireHeader::of::<T>(), msg)
    }

    /// Publish `msg` with an arbitrary header (fault-injection tests).
    pub fn send_with_header(&mut self, header: WireHeader, msg: &T) -> Result<Sent, LinkError> {
        let mut sample = match self.publisher.loan_uninit() {
            Ok(s) => s,
            Err(_) => {
                self.dropped += 1;
                return Ok(Sent::Dropped);
            }
        };
        *sample.user_header_mut() = header;
        let sample = sample.write_payload(Wire(*msg));
        match sample.send() {
            Ok(n) => {
                self.sent += 1;
                Ok(Sent::Delivered(n))
            }
            Err(iceoryx2::port::SendError::UnableToDeliver)
            | Err(iceoryx2::port::SendError::LoanError(_)) => {
                self.dropped += 1;
                Ok(Sent::Dropped)
            }
            Err(e) => Err(LinkError::Send {
                service: self.service.path.clone(),
                detail: format!("{e:?}"),
            }),
        }
    }

    /// Connect subscribers that arrived since the last send and deliver the
    /// service's history to them. iceoryx2 does this only inside the
    /// publisher's calls, so a publisher that sends rarely (the planner)
    /// calls this while idle, or a late subscriber never gets the history.
    pub fn update_connections(&self) -> Result<(), LinkError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| LinkError::Send {
                service: self.service.path.clone(),
                detail: format!("update connections: {e:?}"),
            })
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
    /// Messages dropped because no sample memory was free.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
    /// The service.
    pub fn service(&self) -> &Service<T> {
        &self.service
    }
}

/// One received sample, copied out of shared memory.
#[derive(Debug, Clone, Copy)]
pub struct Received<T> {
    /// The user header as sent.
    pub header: WireHeader,
    /// The payload as sent (not yet validated).
    pub payload: T,
    /// The sending publisher's unique id.
    pub publisher: u128,
}

/// A typed subscriber.
pub struct Receiver<T: WireMessage> {
    subscriber: Subscriber<ipc::Service, Wire<T>, WireHeader>,
    service: Service<T>,
}

impl<T: WireMessage> Receiver<T> {
    /// The next sample, or `None`. Never blocks (one `receive()` call).
    pub fn receive(&self) -> Result<Option<Received<T>>, LinkError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(Received {
                header: *sample.user_header(),
                payload: sample.payload().0,
                publisher: sample.header().publisher_id().value(),
            })),
            Ok(None) => Ok(None),
            Err(e) => Err(LinkError::Receive {
                channel: self.service.channel,
                detail: format!("{e:?}"),
            }),
        }
    }

    /// The service.
    pub fn service(&self) -> &Service<T> {
        &self.service
    }
}
